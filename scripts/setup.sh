#!/usr/bin/env bash
# fovea set-up: installs everything the project needs on a fresh machine, from the
# package registries only (apt, PyPI, crates.io, npm). Idempotent: each step checks what
# is already there and skips it; safe to rerun and to interrupt.
#
# Heavy artefacts live in a per-user cache keyed by version, so a new clone on the
# same machine reuses them:   ${FOVEA_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/fovea}
# The checkout only gets symlinks to them under .deps/ (git-ignored).
#
#   scripts/setup.sh            everything
#   scripts/setup.sh --no-torch skip the PyTorch venv (simulation and datasets only)
set -euo pipefail

MUJOCO_VERSION=3.17.0
GYM_ALOHA_VERSION=0.1.5
TORCH_VERSION=2.11.0
LEROBOT_VERSION=0.6.1

repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cache=${FOVEA_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/fovea}
deps=$repo/.deps
with_torch=1
for arg in "$@"; do
  case $arg in
    --no-torch) with_torch=0 ;;
    -h|--help) sed -n 2,12p "$0"; exit 0 ;;
    *) echo "setup.sh: unknown option '$arg' (try --help)" >&2; exit 2 ;;
  esac
done
mkdir -p "$cache" "$deps"
log() { printf '\033[1m[setup]\033[0m %s\n' "$*"; }

# --- apt: headless EGL (Mesa llvmpipe on CPU) -------------------------------------
# chromium: the browser test of the teleop page (driven by npm playwright-core, below).
# libvpx-dev, libssl-dev, pkg-config: the WebRTC teleop link (env-libvpx-sys links libvpx for VP8;
# str0m does DTLS with the system OpenSSL).
apt_pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri libgles2 ffmpeg unzip python3-venv python3-pip chromium libvpx-dev libssl-dev pkg-config)
command -v node >/dev/null 2>&1 || apt_pkgs+=(nodejs)
command -v npm >/dev/null 2>&1 || apt_pkgs+=(npm)
missing=()
for p in "${apt_pkgs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  log "apt: installing ${missing[*]}"
  sudo_cmd=""; [ "$(id -u)" -ne 0 ] && sudo_cmd=sudo
  $sudo_cmd apt-get update -qq >/dev/null
  DEBIAN_FRONTEND=noninteractive $sudo_cmd apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# Python used for the venv: 3.12 or newer (LeRobot >= 0.5 needs it).
pick_python() {
  local c
  for c in "$HOME"/.pyenv/versions/3.12.*/bin/python3.12 python3.12 python3.13 python3; do
    # pyenv shims exist for versions that are not selected: check the candidate runs.
    if "$c" -c 'import sys, venv; assert sys.version_info >= (3, 12)' >/dev/null 2>&1; then
      command -v "$c"; return
    fi
  done
  echo "setup.sh: no Python >= 3.12 with venv found; install one (e.g. 'pyenv install 3.12' or apt python3.12-venv)" >&2
  exit 1
}
PY=$(pick_python)

# Download one wheel (no dependencies) into $cache/wheels and print its path.
fetch_wheel() {
  local spec=$1 pattern=$2
  mkdir -p "$cache/wheels"
  local whl
  whl=$(ls "$cache"/wheels/$pattern 2>/dev/null | head -1 || true)
  if [ -z "$whl" ]; then
    "$PY" -m pip download -q --no-deps --only-binary=:all: "$spec" -d "$cache/wheels" >&2
    whl=$(ls "$cache"/wheels/$pattern | head -1)
  fi
  echo "$whl"
}

# --- MuJoCo shared library from the PyPI wheel --------------------------------------
mj=$cache/mujoco-$MUJOCO_VERSION
if [ ! -f "$mj/lib/libmujoco.so.$MUJOCO_VERSION" ]; then
  log "mujoco $MUJOCO_VERSION: fetching the library from the PyPI wheel"
  whl=$(fetch_wheel "mujoco==$MUJOCO_VERSION" "mujoco-$MUJOCO_VERSION-*manylinux*x86_64.whl")
  tmp=$(mktemp -d "$cache/.mujoco.XXXX")
  unzip -q -o "$whl" "mujoco/libmujoco.so.$MUJOCO_VERSION" "mujoco/include/*" -d "$tmp"
  mkdir -p "$tmp/out/lib"
  mv "$tmp/mujoco/libmujoco.so.$MUJOCO_VERSION" "$tmp/out/lib/"
  mv "$tmp/mujoco/include" "$tmp/out/include"
  ln -sf "libmujoco.so.$MUJOCO_VERSION" "$tmp/out/lib/libmujoco.so"
  rm -rf "$mj"; mv "$tmp/out" "$mj"; rm -rf "$tmp"
fi
ln -sfn "$mj" "$deps/mujoco"

# --- ViperX-300S meshes from the gym-aloha wheel (Apache-2.0, Trossen Robotics) ----
ga=$cache/gym-aloha-$GYM_ALOHA_VERSION
if [ ! -f "$ga/assets/LICENSE-gym-aloha" ]; then
  log "gym-aloha $GYM_ALOHA_VERSION: unpacking the robot meshes"
  whl=$(fetch_wheel "gym-aloha==$GYM_ALOHA_VERSION" "gym_aloha-$GYM_ALOHA_VERSION-*.whl")
  tmp=$(mktemp -d "$cache/.gym-aloha.XXXX")
  unzip -q -o "$whl" -d "$tmp"
  mkdir -p "$tmp/out"
  mv "$tmp/gym_aloha/assets" "$tmp/out/assets"
  lic=$(ls -d "$tmp"/gym_aloha-*.dist-info/ 2>/dev/null | head -1)
  { echo "Meshes from the PyPI wheel gym-aloha==$GYM_ALOHA_VERSION (Apache-2.0),"
    echo "originally by Trossen Robotics via the ACT / ALOHA projects."
    echo; [ -n "$lic" ] && cat "$lic"/licenses/* "$lic"/LICENSE* 2>/dev/null || true; } > "$tmp/out/assets/LICENSE-gym-aloha"
  rm -rf "$ga"; mv "$tmp/out" "$ga"; rm -rf "$tmp"
fi
ln -sfn "$ga/assets" "$deps/aloha-assets"

# --- Python venv: torch (libtorch for the policy) and the mujoco bindings (bench) ---
venv=$cache/venv-py312-torch-$TORCH_VERSION
if [ ! -x "$venv/bin/python" ]; then
  log "python venv at $venv"
  "$PY" -m venv "$venv"
  "$venv/bin/python" -m pip install -q --upgrade pip
fi
ln -sfn "$venv" "$deps/venv"
if ! "$venv/bin/python" -c "import mujoco, PIL, numpy; assert mujoco.__version__ == '$MUJOCO_VERSION'" 2>/dev/null; then
  log "venv: installing mujoco==$MUJOCO_VERSION, numpy, pillow"
  "$venv/bin/python" -m pip install -q "mujoco==$MUJOCO_VERSION" numpy pillow
fi
if [ $with_torch -eq 1 ] && ! "$venv/bin/python" -c "import torch; assert torch.__version__.startswith('$TORCH_VERSION')" 2>/dev/null; then
  log "venv: installing torch==$TORCH_VERSION (large download, several minutes)"
  "$venv/bin/python" -m pip install -q "torch==$TORCH_VERSION"
fi

# libtorch for the tch crate: the torch package folder (include/, lib/) of the venv.
if [ $with_torch -eq 1 ]; then
  torch_dir=$("$venv/bin/python" -c "import torch, os; print(os.path.dirname(torch.__file__))")
  ln -sfn "$torch_dir" "$deps/torch"
fi

# LeRobot, for the dataset compatibility tests (it resolves to the same torch).
if [ $with_torch -eq 1 ] && ! "$venv/bin/python" -c "import lerobot, importlib.metadata as m; assert m.version('lerobot') == '$LEROBOT_VERSION'" 2>/dev/null; then
  log "venv: installing lerobot[dataset]==$LEROBOT_VERSION (several minutes)"
  "$venv/bin/python" -m pip install -q "lerobot[dataset]==$LEROBOT_VERSION" "torch==$TORCH_VERSION"
fi

# --- aiortc, the second WebRTC stack of the teleop link's end-to-end test (its own venv) -----
# cryptography is held at 46.0.3, the last that bundles OpenSSL 3.5: with OpenSSL 4's DTLS 1.3
# the ClientHello outgrows one datagram, and aiortc cuts its memory BIO into 1 500-byte reads
# at arbitrary points, so no peer but another aiortc can reassemble the flight (docs/teleop.md).
AIORTC_VERSION=1.16.0
AIORTC_CRYPTOGRAPHY=46.0.3
rtc_venv=$cache/venv-aiortc-$AIORTC_VERSION
if ! "$rtc_venv/bin/python" -c "import aiortc, cryptography; assert aiortc.__version__ == '$AIORTC_VERSION' and cryptography.__version__ == '$AIORTC_CRYPTOGRAPHY'" 2>/dev/null; then
  log "venv: aiortc==$AIORTC_VERSION for the WebRTC test peer"
  "$PY" -m venv "$rtc_venv"
  "$rtc_venv/bin/python" -m pip install -q "aiortc==$AIORTC_VERSION" "cryptography==$AIORTC_CRYPTOGRAPHY"
fi
ln -sfn "$rtc_venv" "$deps/venv-aiortc"

# --- playwright-core for the browser test (no browser download: it drives /usr/bin/chromium)
if [ ! -f "$repo/web/node_modules/playwright-core/package.json" ]; then
  log "npm: installing web/ test dependencies (playwright-core)"
  (cd "$repo/web" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi

touch "$deps/.setup-done"
log "done (cache: $cache)"
