#!/usr/bin/env bash
# hold.sh CMD...: run CMD (a build, tests, a benchmark) with the protocol's running fovea
# processes paused (SIGSTOP, then SIGCONT), so that the two never share the cores (libtorch
# slows 3–8× beside a compiler). The run is found through WORK/final/run.pid, the PID written
# when run.sh was started in the background; every pause is logged in WORK/final/pauses.log.
#   WORK=work docs/results/cpu-protocol/hold.sh cargo test --workspace
set -u
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
W=${WORK:-$repo/work}
pidfile=$W/final/run.pid
log=$W/final/pauses.log
pids=""
if [ -f "$pidfile" ]; then
  # run.sh's fovea children and grandchildren (a pipeline's element may be a subshell's child).
  for p in $(cat "$pidfile") $(pgrep -P "$(cat "$pidfile")"); do
    pids="$pids $(pgrep -P "$p" -x fovea)"
    for q in $(pgrep -P "$p"); do pids="$pids $(pgrep -P "$q" -x fovea)"; done
  done
fi
pids=$(echo $pids | tr ' ' '\n' | sort -u | tr '\n' ' ')
echo "$(date -u +%FT%TZ) pause [$pids] for: $*" >> "$log"
[ -n "${pids// }" ] && kill -STOP $pids
"$@"
rc=$?
[ -n "${pids// }" ] && kill -CONT $pids
echo "$(date -u +%FT%TZ) resume [$pids] rc=$rc" >> "$log"
exit $rc
