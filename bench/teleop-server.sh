# Sourced by the teleop benchmarks: start_server LOG ARGS... starts `fovea teleop serve --port 0
# ARGS...` in the background, logging to LOG, and sets `server` (its pid) and `port` (the one
# it chose); rss prints its resident memory. Needs `fovea` (the binary) set.
start_server() {
  local log=$1
  shift
  "$fovea" teleop serve --port 0 "$@" > "$log" 2>&1 &
  server=$!
  port=""
  for _ in $(seq 100); do
    port=$(sed -n 's/^listening on .*:\([0-9]*\)$/\1/p' "$log")
    [ -n "$port" ] && return 0
    sleep 0.1
  done
  cat "$log"
  return 1
}

rss() { echo "$(( $(ps -o rss= -p "$server") / 1024 )) MiB"; }
