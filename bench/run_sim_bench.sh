#!/usr/bin/env bash
# Simulation benchmark of issue 2: fovea's env loop against the Python mujoco loop, same run.
#   bench/run_sim_bench.sh [--env-steps N] [--repeats R]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
fovea=$(scripts/build-release.sh)
exec .deps/venv/bin/python bench/sim_bench.py --fovea "$fovea" --work "${TMPDIR:-/tmp}/fovea-sim-bench" "$@"
