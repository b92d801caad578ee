#!/usr/bin/env bash
# A second pair of 5-minute default runs, in the other order (after, then before), once the CI run has ended.
set -uo pipefail
out=/work/main/runs/timings
while pgrep -f after-ci.sh >/dev/null; do sleep 5; done
for side in after before; do
  d=/tmp/tb-$side
  echo "== run-$side-2 start $(date -u +%T)" >> $out/times.txt
  s=$(date +%s); (cd $d && target/release/supervisor run --actors 2 --duration 300 --seed 1 --run-id tb-$side-2) > $out/run-$side-2.log 2>&1; rc=$?
  echo "run-$side-2 rc=$rc seconds=$(( $(date +%s) - s ))" >> $out/times.txt
done
