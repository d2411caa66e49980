#!/usr/bin/env bash
# The WebRTC link of issue 29 against the WebSocket/JPEG path, real time at 25 Hz, 320×240 per
# eye, on this machine (run it idle): frames per second per eye, the frame-id round trip that
# the server measured (frame sent → first headset message naming it), and the bandwidth per eye.
#   1. fovea's bot over the WebSocket (JPEG), one thread-needle episode: the baseline;
#   2. fovea's bot over WebRTC (the headset app's link, answering on every frame);
#   3. aiortc as the headset app (the second WebRTC stack; 20 Hz headset messages, as the
#      original app), --seconds of recording with the gaze on a fixed point.
#   bench/run_teleop_webrtc.sh [--seconds 30]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
seconds=30
while [ $# -gt 0 ]; do
  case $1 in
    --seconds) seconds=$2; shift 2 ;;
    *) echo "usage: $0 [--seconds S]" >&2; exit 2 ;;
  esac
done
python=$repo/.deps/venv-aiortc/bin/python
[ -x "$python" ] || { echo "$python is missing: run scripts/setup.sh" >&2; exit 1; }
fovea=$(scripts/build-release.sh)
work=$(mktemp -d)
source bench/teleop-server.sh
server=""
trap '[ -n "$server" ] && kill "$server" 2>/dev/null; rm -rf "$work"' EXIT
# WebRTC stacks offer no loopback candidates: the address this host routes from.
host=$(python3 -c 'import socket; s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.connect(("198.51.100.1", 9)); print(s.getsockname()[0])')
echo "machine: $(getconf _NPROCESSORS_ONLN) cores, $(grep -m1 '^model name' /proc/cpuinfo | cut -d: -f2 | xargs); $(date -u +%FT%TZ)"
echo "server: real time at 25 Hz, 320x240 per eye; WebRTC on $host (VP8 at 500 kbit/s per eye)"

# round_trip DATASET: the server's frame-id round trip of the saved episode.
round_trip() {
  python3 - "$1/meta/teleop_episodes.jsonl" <<'PY'
import json, sys
e = json.loads(open(sys.argv[1]).read().splitlines()[-1])["latency"]
print(f"round trip mean {e['mean_ms']:.1f} ms, p95 {e['p95_ms']:.1f} ms, max {e['max_ms']:.1f} ms over {e['count']} frames")
PY
}

for transport in websocket webrtc; do
  echo "== fovea's bot over $transport (one episode; a reply to every frame)"
  start_server "$work/serve-$transport.log" --out "$work/d-$transport" --episodes 1 --transport "$transport" \
    --host "$host" --token bench
  "$fovea" teleop bot --host "$host" --port "$port" --token bench --transport "$transport" | grep '^bot'
  wait "$server"
  server=""
  round_trip "$work/d-$transport"
  grep '^WebRTC' "$work/serve-$transport.log" || true
done

echo "== aiortc as the headset app over webrtc (${seconds} s recorded; 20 Hz headset messages)"
start_server "$work/serve-aiortc.log" --out "$work/d-aiortc" --episodes 1 --keep-failed --transport webrtc \
  --host "$host" --token bench
"$python" crates/fovea/tests/python/webrtc_headset.py "http://$host:$port" --token bench --save \
  --record-s "$seconds" > "$work/aiortc.json"
wait "$server"
server=""
python3 - "$work/aiortc.json" <<'PY'
import json, sys
r = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
for name, e in zip(["left", "right"], r["eyes"]):
    print(f"aiortc {name} eye: {e['frames_per_s']:.1f} frames/s while recording, {e['decoded']} decoded of "
          f"{e['frames']}, ids rising: {e['increasing']}, {e['payload_kbit_per_s']:.0f} kbit/s of RTP payload")
print(f"aiortc: {r['feedback_per_s']:.1f} feedback messages/s; errors: {r['errors'] or 'none'}")
PY
round_trip "$work/d-aiortc"
grep '^WebRTC' "$work/serve-aiortc.log" || true
