#!/usr/bin/env bash
# Run actors on a host other than the learner's: they join the run on the learner's host
# (started with `deploy/launch.sh --actors N --listen tls/0.0.0.0:7447 --keys keys/RUN/learner`)
# through the bridge, with this host's keys of the run (`supervisor keys`). Give this host the
# same --config and --seed as the learner's.
#
#   deploy/actors.sh --connect tls/10.0.0.1:7447 --keys keys/RUN/actors-0
#
# Ctrl-C stops this host's actors (their last batches cross first); the host also stops when
# the learner's host has been silent for [services] link_silence (30 s). See deploy/REMOTE.md.
set -euo pipefail

tool=actors.sh
source "$(dirname "${BASH_SOURCE[0]}")/build-release.sh"

exec "$root/target/release/supervisor" actors "$@"
