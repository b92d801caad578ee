#!/usr/bin/env bash
# Issue 36 item 6: clean builds of b23ba9a (before the redesign) and HEAD (after), same machine, one sitting.
set -uo pipefail
out=/work/main/runs/timings
B=/tmp/tb-before; A=/tmp/tb-after; C=/tmp/ci-before
head=$(git -C /work/main rev-parse HEAD)
rm -rf $B $A $C
git clone -q /work/main $B && git -C $B checkout -q b23ba9a
git clone -q /work/main $A && git -C $A checkout -q $head
git clone -q /work/main $C && git -C $C checkout -q b23ba9a
for d in $B $A $C; do (cd $d && cargo fetch -q); done
t() { local name=$1; shift; local s=$(date +%s); echo "== $name start $(date -u +%T)" >> $out/times.txt; "$@" > $out/$name.log 2>&1; local rc=$?; local e=$(date +%s); echo "$name rc=$rc seconds=$((e-s))" >> $out/times.txt; }
echo "machine: $(grep -m1 'model name' /proc/cpuinfo) family $(grep -m1 'cpu family' /proc/cpuinfo | cut -d: -f2) $(nproc) cores; before b23ba9a after $head; $(date -u)" > $out/times.txt
t replay-before bash -c "cd $B && CARGO_TARGET_DIR=$B/target-replay cargo build --release -p throng-replay --bin replay-server"
t replay-after  bash -c "cd $A && CARGO_TARGET_DIR=$A/target-replay cargo build --release -p throng-replay --bin replay-server"
t release-before bash -c "cd $B && cargo build --release --workspace --bins --timings"
t release-after  bash -c "cd $A && cargo build --release --workspace --bins --timings"
t run-before bash -c "cd $B && target/release/supervisor run --actors 2 --duration 300 --seed 1 --run-id tb-before"
t run-after  bash -c "cd $A && target/release/supervisor run --actors 2 --duration 300 --seed 1 --run-id tb-after"
t ci-before bash -c "cd $C && bash .ci/run"
echo "done $(date -u)" >> $out/times.txt
