#!/usr/bin/env bash
# The learner's update against PyTorch's, in one sitting: for 2 threads and 1, three rounds, each
# round `learner bench` then learner/reference/pytorch_update.py (whose header says how to make
# the throwaway virtualenv, here /tmp/torchenv). Run from the repository's root after
# `cargo build --release --workspace`, with nothing else running; prints each bench's lines.
set -eu
PY=${PY:-/tmp/torchenv/bin/python}
for threads in 2 1; do
  for round in 1 2 3; do
    echo "== threads $threads round $round: burn"
    RAYON_NUM_THREADS=$threads target/release/learner bench --updates 100
    echo "== threads $threads round $round: pytorch"
    "$PY" learner/reference/pytorch_update.py --threads "$threads" --updates 100
  done
done
