#!/usr/bin/env bash
# Teleop soak (issue 16): one server, N scripted-bot episodes back to back, each on a new
# connection; the server's resident memory after every episode (frames stream to disk as they
# are recorded, so it stays flat), and the dataset validated at the end.
#   bench/run_teleop_soak.sh [--episodes N] [--size WxH] [--realtime]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
episodes=20
size=320x240
mode=--lockstep
while [ $# -gt 0 ]; do
  case $1 in
    --episodes) episodes=$2; shift 2 ;;
    --size) size=$2; shift 2 ;;
    --realtime) mode=""; shift ;;
    *) echo "usage: $0 [--episodes N] [--size WxH] [--realtime]" >&2; exit 2 ;;
  esac
done
fovea=$(scripts/build-release.sh)
work=$(mktemp -d)
source bench/teleop-server.sh
trap 'kill "$server" 2>/dev/null || true; rm -rf "$work"' EXIT
w=${size%x*}; h=${size#*x}
start_server "$work/serve.log" --out "$work/d" --width "$w" --height "$h" $mode
echo "machine: $(getconf _NPROCESSORS_ONLN) cores; ${w}x${h}; server ${mode:---realtime}; $episodes episodes"
echo "server RSS at start: $(rss)"
first=""
for k in $(seq "$episodes"); do
  line=$("$fovea" teleop bot --port "$port" --episodes 1 | tail -1)
  now=$(( $(ps -o rss= -p "$server") / 1024 ))
  [ -z "$first" ] && first=$now
  echo "episode $k: server RSS $now MiB ($(( now - first )) MiB since episode 1) — $line"
done
kill "$server"
wait "$server" 2>/dev/null || true
"$fovea" dataset validate "$work/d"
