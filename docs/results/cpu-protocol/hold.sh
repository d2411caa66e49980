#!/usr/bin/env bash
# hold.sh CMD...: run CMD (a build, tests, a benchmark) with the protocol's running fovea
# processes paused (SIGTSTP, then SIGCONT), so that the two never share the cores (libtorch
# slows 3–8× beside a compiler). A training counts the time it stood stopped by SIGTSTP and
# leaves it out of summary.json's training_time_s (fovea_policy::pause); any other fovea
# process stops as with SIGSTOP. The runs are found through the PID written
# when run.sh or ablation.sh was started in the background (WORK/final/run.pid,
# WORK/ablation/run.pid); every pause is logged in WORK/final/pauses.log.
#   WORK=work docs/results/cpu-protocol/hold.sh cargo test --workspace
set -u
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
W=${WORK:-$repo/work}
log=$W/final/pauses.log
mkdir -p "$W/final"
pids=""
# run.sh's (final/) and ablation.sh's (ablation/) fovea children and grandchildren (a
# pipeline's element may be a subshell's child).
for pidfile in "$W/final/run.pid" "$W/ablation/run.pid"; do
  [ -f "$pidfile" ] || continue
  for p in $(cat "$pidfile") $(pgrep -P "$(cat "$pidfile")"); do
    pids="$pids $(pgrep -P "$p" -x fovea)"
    for q in $(pgrep -P "$p"); do pids="$pids $(pgrep -P "$q" -x fovea)"; done
  done
done
pids=$(echo $pids | tr ' ' '\n' | sort -u | tr '\n' ' ')
echo "$(date -u +%FT%TZ) pause [$pids] for: $*" >> "$log"
[ -n "${pids// }" ] && kill -TSTP $pids
"$@"
rc=$?
[ -n "${pids// }" ] && kill -CONT $pids
echo "$(date -u +%FT%TZ) resume [$pids] rc=$rc" >> "$log"
exit $rc
