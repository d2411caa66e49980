# Sourced by the project's scripts: the shared cache and the cargo target folder.
# A per-user target folder lets a fresh clone (CI) reuse compiled dependencies (NOTES.md).
FOVEA_CACHE=${FOVEA_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/fovea}
export FOVEA_CACHE
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$FOVEA_CACHE/target}
# PyTorch and llvmpipe: one thread per process keeps the 2-core machine responsive in tests.
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}
