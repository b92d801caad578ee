#!/usr/bin/env bash
# Run actors on a host other than the learner's: they join run --run-id on the learner's host
# (started with `deploy/launch.sh --actors N --remote-actors M --listen tcp/0.0.0.0:7447`)
# through the Zenoh bridge. Give this host the same --config and --seed as the learner's.
#
#   deploy/actors.sh --run-id RUN --connect tcp/10.0.0.1:7447 --actors 4 --first-actor 2
#
# Ctrl-C stops this host's actors (their last batches cross first); the host also stops when
# the learner's host has been silent for 30 s. See deploy/REMOTE.md.
set -euo pipefail

tool=actors.sh
source "$(dirname "${BASH_SOURCE[0]}")/build-release.sh"

exec "$root/target/release/supervisor" actors "$@"
