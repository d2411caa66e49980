#!/usr/bin/env bash
# Set-up (idempotent) and a release build of the CLI; prints the binary's path on stdout.
# Shared by scripts/fovea and the benchmarks in bench/.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
source scripts/env.sh
scripts/setup.sh >&2
cargo build --release --locked -p fovea >&2
echo "$CARGO_TARGET_DIR/release/fovea"
