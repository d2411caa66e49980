#!/usr/bin/env bash
# Teleop robustness benchmark (issue 16): the server at its real-time 25 Hz on loopback; one bot
# episode, then a flood of mutated, malformed, oversize and binary messages (and valid controls)
# from one connection, then two more bot episodes. Prints the bot's frames/s before and after
# the flood (the flood must cost the next operator nothing), what the flood sent and got back,
# and the server's resident memory before and after.
#   bench/run_teleop_fuzz.sh [--messages N] [--seconds S]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
messages=100000
seconds=15
while [ $# -gt 0 ]; do
  case $1 in
    --messages) messages=$2; shift 2 ;;
    --seconds) seconds=$2; shift 2 ;;
    *) echo "usage: $0 [--messages N] [--seconds S]" >&2; exit 2 ;;
  esac
done
fovea=$(scripts/build-release.sh)
work=$(mktemp -d)
source bench/teleop-server.sh
trap 'kill "$server" 2>/dev/null || true; rm -rf "$work"' EXIT
start_server "$work/serve.log" --out "$work/d"
echo "machine: $(getconf _NPROCESSORS_ONLN) cores; server real-time at 25 Hz, 320x240, loopback"
echo "server RSS at start: $(rss)"
echo "== bot episode before the flood"
"$fovea" teleop bot --port "$port" --episodes 1 | tail -1
echo "server RSS before the flood: $(rss)"
echo "== flood: at most $messages messages in $seconds s"
"$fovea" teleop fuzz --port "$port" --messages "$messages" --seconds "$seconds"
echo "server RSS after the flood: $(rss)"
for k in 1 2; do
  echo "== bot episode $k after the flood"
  "$fovea" teleop bot --port "$port" --episodes 1 | tail -1
done
echo "server RSS at the end: $(rss)"
