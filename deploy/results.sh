#!/usr/bin/env bash
# Reproduce RESULTS.md's table: train each recipe (deploy/configs/<name>.toml: td3, ddpg,
# dqn-crowdnav, td3-crowdnav; dqn is the defaults) on each seed, evaluate every policy and the
# Social Force and ORCA robots in the hallway and the CrowdNav protocol, and rewrite the table
# (95 % confidence intervals) and figures between RESULTS.md's markers.
#
#   deploy/results.sh                                   # dqn,td3 x seeds 1,2,3 x 30 min
#   deploy/results.sh --recipes dqn,td3,dqn-crowdnav,td3-crowdnav
#   deploy/results.sh --recipes dqn --seeds 1 --duration 600
#
# Trained runs (runs/results-<recipe>-s<seed>) are kept and not trained again, so an interrupted
# experiment continues where it stopped. Options: see `deploy/results.sh --help`.
set -euo pipefail

tool=results.sh
source "$(dirname "${BASH_SOURCE[0]}")/build-release.sh"

exec "$root/target/release/experiments" results "$@"
