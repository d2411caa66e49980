#!/usr/bin/env bash
# The test command of the README: set-up (idempotent), then every test of the workspace.
#   scripts/test.sh [cargo test arguments...]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
source scripts/env.sh
scripts/setup.sh
cargo test --workspace --locked "$@"
