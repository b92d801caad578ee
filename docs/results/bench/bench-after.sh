#!/usr/bin/env bash
# Benches measured alone (2026-12-22): learner bench of d8736e9 (/tmp/learner-old, built from a
# worktree of that commit) against f81e126 (the learner in algo/, train/, cpu/), alternating;
# bench-link TLS vs TCP (alternating).
set -u
cd /work/main
for i in 1 2; do
  echo "== learner bench old ($i)"; /tmp/learner-old bench --updates 50 2>&1 | grep -v "^\s*$" | tail -8
  echo "== learner bench new ($i)"; target/release/learner bench --updates 50 2>&1 | grep -v "^\s*$" | tail -8
done
for i in 1 2 3; do
  echo "== bench-link TLS ($i)"; target/release/supervisor bench-link --seconds 5 --rounds 2 2>&1 | grep "round\|error"
  echo "== bench-link TCP ($i)"; target/release/supervisor bench-link --seconds 5 --rounds 2 --insecure 2>&1 | grep "round\|error"
done
