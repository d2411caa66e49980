#!/usr/bin/env bash
# Records the golden cases against the original implementation (human-vision, its LeRobot
# fork's flare policy): fovea writes each case's weights (exported in the original's layout) and
# inputs, the original's code predicts, record.py keeps the outputs. Needs the original's source
# (a git checkout or bare repository of github.com/ian-chuang/human-vision) and network access for
# its Python dependencies, which go to a scratch folder beside the models, not into the project.
#   crates/fovea-policy/tests/golden/human-vision/record.sh HUMAN_VISION_GIT [SCRATCH]
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
repo=$(cd "$here/../../../../.." && pwd)
original=${1:?usage: record.sh HUMAN_VISION_GIT [SCRATCH]}
scratch=${2:-$repo/work/human-vision-golden}
python=$repo/.deps/venv/bin/python
mkdir -p "$scratch"
rm -rf "$scratch/src" && mkdir -p "$scratch/src"
git_dir=$(git -C "$original" rev-parse --absolute-git-dir)
git --git-dir="$git_dir" archive HEAD lerobot | tar -x -C "$scratch/src"
git --git-dir="$git_dir" rev-parse HEAD > "$here/ORIGINAL_COMMIT"
# The original's imports beyond the project's venv (torch, torchvision, safetensors, draccus are there).
"$repo/.deps/venv/bin/pip" install --quiet --target "$scratch/pydeps" --no-deps \
  timm==1.0.32 segmentation-models-pytorch==0.5.0 torchcfm==1.0.7 pot==0.9.7.post1 imageio scipy dinov2
cd "$repo"
source scripts/env.sh
FOVEA_HUMAN_VISION_GOLDEN_OUT="$scratch/models" cargo test -p fovea-policy --lib -- \
  human_vision::tests::imported_policies_predict_what_the_original_predicts --exact
cd "$scratch/src/lerobot"
export PYTHONPATH="$scratch/pydeps:."
"$python" "$here/record.py" "$scratch/models" "$here"/*/
"$python" -c "import torch, torchvision, timm, segmentation_models_pytorch as smp; print(f'torch {torch.__version__}, torchvision {torchvision.__version__}, timm {timm.__version__}, smp {smp.__version__}')" \
  > "$here/RECORDED_WITH"
