#!/usr/bin/env bash
# Makes the run's keys and stores them as Kubernetes Secrets: the learner host's (with the
# weights signing key) in throng-keys-learner, each actor host's in throng-keys-actors-<k>.
# Run it once per run, from the repository's root, with kubectl pointed at the cluster:
#   deploy/k8s/keys.sh
# The run id, the hosts and the learner's Service name must match learner.yaml and actors.yaml
# (a test checks that they do).
set -euo pipefail
out=${KEYS_OUT:-keys/crowd1}
supervisor=${SUPERVISOR:-target/release/supervisor}
"$supervisor" keys --run-id crowd1 --learner-actors 2 --actor-hosts 4 --actors-per-host 2 --learner-names throng-learner --out "$out"
for dir in "$out"/*/; do
    name=$(basename "$dir")
    kubectl create secret generic "throng-keys-$name" --from-file="$dir"
done
