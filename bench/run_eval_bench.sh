#!/usr/bin/env bash
# Evaluation benchmark of issue 14 (item 5): `fovea eval` rollouts per minute with N
# environments against a Python loop (mujoco + the PyTorch twin) on the same scene, same run.
#   bench/run_eval_bench.sh [--envs 1,10] [--episodes N] [--visual cpu,decimated]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
fovea=$(scripts/build-release.sh)
exec .deps/venv/bin/python bench/eval_bench.py --fovea "$fovea" --work "${TMPDIR:-/tmp}/fovea-eval-bench" "$@"
