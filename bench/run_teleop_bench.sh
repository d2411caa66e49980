#!/usr/bin/env bash
# Teleop streaming benchmark of issue 6: the server at its real-time 25 Hz with the scripted bot
# on loopback — stereo frames per second received, and the frame-id round trip (mean, p95,
# max) that the server measured over each saved episode, while the simulation and IK run.
#   bench/run_teleop_bench.sh [--episodes N] [--sizes "320x240 640x480"]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
episodes=2
sizes="320x240 640x480"
while [ $# -gt 0 ]; do
  case $1 in
    --episodes) episodes=$2; shift 2 ;;
    --sizes) sizes=$2; shift 2 ;;
    *) echo "usage: $0 [--episodes N] [--sizes \"WxH ...\"]" >&2; exit 2 ;;
  esac
done
fovea=$(scripts/build-release.sh)
work=$(mktemp -d)
source bench/teleop-server.sh
server=""
# A failed bot run must not leave its server running.
trap '[ -n "$server" ] && kill "$server" 2>/dev/null; rm -rf "$work"' EXIT
echo "machine: $(getconf _NPROCESSORS_ONLN) cores; $episodes bot episode(s) per size; server real-time at 25 Hz"
for size in $sizes; do
  w=${size%x*}; h=${size#*x}
  start_server "$work/serve-$size.log" --out "$work/d-$size" --width "$w" --height "$h" --episodes "$episodes"
  echo "== ${w}x${h} (both eyes per frame)"
  "$fovea" teleop bot --port "$port" --episodes "$episodes"
  wait "$server"
  tail -1 "$work/serve-$size.log"
done
