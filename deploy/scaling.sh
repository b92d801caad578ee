#!/usr/bin/env bash
# The scaling experiment: one timed training run per actor count, then a CSV and a PNG plot of
# env steps/s, transitions ingested/s and learner updates/s against the number of actors.
#
#   deploy/scaling.sh --actors 1,2,4,8 --duration 60 [--config FILE] [--set KEY=VALUE] [--out DIR]
#
# Writes DIR/scaling.csv and DIR/scaling.png (default DIR: runs/scaling-<time>); every run's
# own directory is kept under runs/ as well.
#
# Remote actors (deploy/REMOTE.md): every run also gets M actors on another host, joined through
# the bridge (mutual TLS, with keys made for each run under DIR/keys/, which the other host must
# see at the same path; --insecure for plain TCP); by default a second iceoryx2 domain of this
# machine plays that host:
#
#   deploy/scaling.sh --actors 1,2 --duration 60 --remote-actors 2
#   deploy/scaling.sh --actors 1,2 --remote-actors 8 --listen tls/0.0.0.0:7447 \
#     --connect tls/10.0.0.1:7447 --remote-command "ssh host2 /opt/throng/target/release/supervisor"
set -euo pipefail

tool=scaling.sh
source "$(dirname "${BASH_SOURCE[0]}")/build-release.sh"

exec "$root/target/release/experiments" scaling "$@"
