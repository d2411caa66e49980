#!/usr/bin/env bash
# Loader benchmark of issue 3: fovea's uint8 window cache against LeRobot's DataLoader.
#   bench/run_loader_bench.sh [--batches N] [--workers W]
# Collects a 10-episode zed_cam_left dataset first if it is not there (about a minute).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
fovea=$(scripts/build-release.sh)
data="${TMPDIR:-/tmp}/fovea-loader-bench/thread_needle_10"
if ! "$fovea" dataset validate "$data" >/dev/null 2>&1; then
  rm -rf "$data"
  "$fovea" collect scripted --episodes 10 --cameras zed_cam_left --out "$data" >&2
fi
exec .deps/venv/bin/python bench/loader_bench.py --fovea "$fovea" --dataset "$data" "$@"
