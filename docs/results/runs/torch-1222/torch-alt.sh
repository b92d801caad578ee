#!/usr/bin/env bash
# torch-alt.sh ROUNDS: learner bench and the PyTorch references (2.15, 2.16), alternating, 2 threads then 1.
cd /work/main
for T in 2 1; do
for r in $(seq $1); do
  echo "T=$T round $r burn: $(RAYON_NUM_THREADS=$T runs/exp/bin/learner bench --updates 100 | grep -oE '^[a-z0-9]+: [0-9.]+ ms median per update \([0-9.]+ mean' | sed 's/ ms median per update (/ /; s/ mean//' | tr '\n' ' ')"
  for v in 215 env; do
  echo "T=$T round $r torch$v: $(/tmp/torch$v/bin/python learner/reference/pytorch_update.py --threads $T --updates 100 2>/dev/null | grep -oE '[a-z0-9]+: [0-9.]+ ms median per update \([0-9.]+ mean' | sed 's/ ms median per update (/ /; s/ mean//' | tr '\n' ' ')"
  done
done; done
