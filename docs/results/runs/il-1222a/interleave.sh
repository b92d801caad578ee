#!/usr/bin/env bash
# interleave.sh RUNID [supervisor args]: a 300-s run; from 40 s, every 15 s, the whole run is
# frozen (SIGSTOP) while `learner bench --updates 50` runs alone, then thawed.
# Run from the repository root. Logs (runs/exp/RUNID-freeze.log) "t_start t_end" (learner time_s) of each freeze and the bench lines.
set -u
cd "$(git rev-parse --show-toplevel)"
BIN=${BIN:-target/release}
mkdir -p runs/exp
id=$1; shift
alg=${ALG:-dqn}
log=runs/exp/$id-freeze.log; : > $log
$BIN/supervisor run --actors 2 --duration ${DUR:-300} --run-id "$id" "$@" > runs/exp/$id.out 2>&1 &
sup=$!
sleep 40
lt() { python3 -c "
import json,os,time
f='runs/$id/metrics.jsonl'
r=[json.loads(l) for l in open(f) if '\"kind\":\"learner\"' in l][-1]
print(round(r['wall']['time_s']+time.time()-os.path.getmtime(f),2))"; }
while kill -0 $sup 2>/dev/null; do
  t0=$(lt)
  pids="$sup $(pgrep -P $sup | tr '\n' ' ')"
  kill -STOP $pids 2>/dev/null
  b=$($BIN/learner bench --updates 50 --algorithm $alg 2>&1 | tail -1)
  kill -CONT $pids 2>/dev/null
  t1=$(lt)
  echo "$t0 $t1 $b" >> $log
  sleep 15
done
