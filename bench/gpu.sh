#!/usr/bin/env bash
# Table 1 on a GPU (issue 14, item 6): the paper preset's training step at batch 64 for
# crop+8obs, crop+1obs, 8obs and 1obs, fovea against its PyTorch twin (bench/policy_torch.py)
# on the same card — seconds per step, samples per second, peak GPU memory — with the paper's
# Table 1 beside it, and 10 rollouts of the published crop+8obs weights with CUDA inference.
#
#   bench/gpu.sh [--steps N] [--policy-variants "crop+8obs 1obs"] [--no-eval]
#
# Made for a GPU machine without Rust: build here (scripts/build-release.sh), carry the binary
# and MuJoCo, and point FOVEA at the binary. libtorch is the one of the machine's python3
# PyTorch (torch/lib, found through python3; it must be the version the binary was built
# against, 2.11.0). Writes every JSON line and the table to ${OUT:-out/gpu}/.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
steps=200
variants="crop+8obs crop+1obs 8obs 1obs"
evaluate=1
while [ $# -gt 0 ]; do
  case $1 in
    --steps) steps=$2; shift 2 ;;
    --policy-variants) variants=$2; shift 2 ;;
    --no-eval) evaluate=0; shift ;;
    *) echo "usage: $0 [--steps N] [--policy-variants LIST] [--no-eval]" >&2; exit 2 ;;
  esac
done
fovea=${FOVEA:-$(scripts/build-release.sh)}
python=${PYTHON:-python3}
torchlib=$("$python" -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')
export LD_LIBRARY_PATH="$torchlib:${LD_LIBRARY_PATH:-}"
out=${OUT:-out/gpu}
mkdir -p "$out"
lines=$out/steps.jsonl
: > "$lines"
"$python" -c 'import torch; assert torch.cuda.is_available(), "no CUDA device visible to PyTorch"; print("device:", torch.cuda.get_device_name(0))' | tee "$out/device.txt"
for v in $variants; do
  echo "== $v: $steps steps at batch 64 (paper preset), fovea then PyTorch"
  "$fovea" policy bench --preset paper --policy-variant "$v" --batch-size 64 --steps "$steps" --device cuda | tee -a "$lines"
  "$python" bench/policy_torch.py --preset paper --policy-variant "$v" --batch-size 64 --steps "$steps" --device cuda \
    --head linear | tee -a "$lines"
done
"$python" - "$lines" <<'EOF' | tee "$out/table1.md"
import json, sys
paper = {"crop+8obs": ("8 h 5 min", 5762), "crop+1obs": ("4 h 25 min", 2226),
         "8obs": ("12 h 15 min", 30720), "1obs": ("4 h 20 min", 5194)}
rows = [json.loads(l) for l in open(sys.argv[1]) if l.startswith("{")]
print("| variant | fovea s/step | PyTorch s/step | fovea / PyTorch | fovea 100k steps | fovea GPU MiB | PyTorch GPU MiB (peak allocated) | paper time | paper MiB |")
print("|---|---|---|---|---|---|---|---|---|")
for v in paper:
    f = next((r for r in rows if r["variant"] == v and r["impl"] == "fovea"), None)
    t = next((r for r in rows if r["variant"] == v and r["impl"] == "pytorch"), None)
    if not f or not t:
        continue
    fs, ts = f["ms_per_step"] / 1000, t["step_ms"] / 1000
    hours = fs * 100_000 / 3600
    print(f"| {v} | {fs:.3f} | {ts:.3f} | {fs / ts:.2f}× | {int(hours)} h {round(hours % 1 * 60)} min "
          f"| {f.get('cuda_process_bytes', 0) / 2**20:.0f} | {t.get('cuda_process_bytes', 0) / 2**20:.0f} "
          f"({t.get('cuda_peak_allocated_bytes', 0) / 2**20:.0f}) "
          f"| {paper[v][0]} | {paper[v][1]} |")
EOF
if [ "$evaluate" = 1 ]; then
  echo "== 10 rollouts of the published crop+8obs weights, CUDA inference"
  start=$(date +%s)
  "$fovea" eval --checkpoint docs/results/cpu-protocol/weights/crop+8obs.safetensors --episodes 10 \
    --task-variants in-distribution --device cuda --media 0 --out "$out/eval-cuda" | tee "$out/eval.txt"
  echo "wall time: $(( $(date +%s) - start )) s" | tee -a "$out/eval.txt"
fi
echo "written: $out/ (steps.jsonl, table1.md, eval.txt)"
