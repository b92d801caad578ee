#!/usr/bin/env bash
# Launch a throng training run: one replay server, one learner and N actors (plus a greedy
# evaluator when learner.eval_interval > 0), all with one run id and seed, watched by the
# supervisor. Ctrl-C stops the run in order (a second Ctrl-C forces it).
#
#   deploy/launch.sh --actors 2                       # the embedded default config, until Ctrl-C
#   deploy/launch.sh --actors 4 --duration 3600 --config deploy/configs/ddpg.toml
#   deploy/launch.sh --actors 2 --lockstep --seed 7   # reproducible rounds
#
# Options (all passed to `supervisor run`; see `deploy/launch.sh --help`):
#   --actors N  --config FILE  --seed S  --duration SECONDS  --run-id ID  --lockstep
#   --set KEY=VALUE (repeatable, e.g. --set scenario.pedestrians=5)
set -euo pipefail

tool=launch.sh
source "$(dirname "${BASH_SOURCE[0]}")/build-release.sh"

exec "$root/target/release/supervisor" run "$@"
