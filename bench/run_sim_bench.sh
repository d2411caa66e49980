#!/usr/bin/env bash
# Simulation benchmark of issue 2: fovea's env loop against the Python mujoco loop, same run.
#   bench/run_sim_bench.sh [--env-steps N] [--repeats R]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
source scripts/env.sh
scripts/setup.sh >&2
cargo build --release --locked -p fovea >&2
exec .deps/venv/bin/python bench/sim_bench.py --fovea "$CARGO_TARGET_DIR/release/fovea" --work "${TMPDIR:-/tmp}/fovea-sim-bench" "$@"
