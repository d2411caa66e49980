#!/usr/bin/env bash
# Policy benchmark of issue 4: one training step (forward, backward, clip, AdamW) and the
# inference latency of one action chunk, fovea against the same architecture in PyTorch.
#   bench/run_policy_bench.sh [--preset cpu|paper] [--policy-variants LIST] [--steps N] [--repeats R] [--inference]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
fovea=$(scripts/build-release.sh)
exec .deps/venv/bin/python bench/policy_bench.py --fovea "$fovea" "$@"
