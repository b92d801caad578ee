#!/usr/bin/env bash
# Waits for before-after.sh, then the fresh-clone .ci/run of HEAD (the "after", and the stop's CI check).
set -uo pipefail
out=/work/main/runs/timings
while pgrep -f before-after.sh >/dev/null; do sleep 10; done
rm -rf /tmp/ci-check && git clone -q /work/main /tmp/ci-check
echo "== ci-after start $(date -u +%T) at $(git -C /tmp/ci-check rev-parse --short HEAD)" >> $out/times.txt
s=$(date +%s); (cd /tmp/ci-check && bash .ci/run) > $out/ci-after.log 2>&1; rc=$?
echo "ci-after rc=$rc seconds=$(( $(date +%s) - s ))" >> $out/times.txt
