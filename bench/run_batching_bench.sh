#!/usr/bin/env bash
# Rollout invariance and its cost (issue 32): which layouts change a rollout under each
# batching mode, and per-rollout's rollouts/min against across-envs' in alternating rounds.
#   bench/run_batching_bench.sh [--seeds A..B] [--rounds N] [--skip-invariance] [--skip-cost]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
fovea=$(scripts/build-release.sh)
exec .deps/venv/bin/python bench/batching_bench.py --fovea "$fovea" --work "${TMPDIR:-/tmp}/fovea-batching-bench" "$@"
