#!/usr/bin/env bash
# Proof that a change of structure changed no behaviour (issue 31): the same artefacts from two
# fovea binaries, compared value by value.
#   scripts/behaviour-check.sh record BIN OUT   datasets, training losses and evaluation episodes
#   scripts/behaviour-check.sh compare A B      every table and JSON value of two records equal
# What a record holds:
#   datasets/TASK       `fovea collect scripted`, 2 episodes of every task of the registry
#                       (all six cameras at 64×48, PNG in parquet)
#   train/VARIANT       50 steps of every policy variant at the tiny preset on the thread-needle
#                       dataset: metrics.jsonl (the losses and gradient norm of every 10th
#                       step) and the step-50 checkpoint (live and EMA weights, optimiser state),
#                       byte for byte
#   eval                the published crop+8obs weights on the first 10 published seeds of every
#                       task variant (episodes.jsonl)
# compare ignores only what cannot be equal between two builds: timings, memory figures, the
# CPU model, library-version strings, absolute paths and each record's own folder name.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
usage="usage: behaviour-check.sh record BIN OUT | compare A B"

record() {
  local bin=$1 out=$2
  [ -x "$bin" ] || { echo "behaviour-check: $bin is not an executable fovea" >&2; exit 1; }
  mkdir -p "$out/datasets" "$out/train"
  # The registry at the time of issue 31 (both binaries of a comparison have it).
  local tasks="thread-needle peg-insertion slot-insertion hook-package pour-test-tube cube-transfer color-cubes"
  for task in $tasks; do
    [ -f "$out/datasets/$task/meta/info.json" ] && continue
    echo "collect $task"
    "$bin" collect scripted --task "$task" --episodes 2 --width 64 --height 48 \
      --out "$out/datasets/$task" > "$out/datasets/$task.log" 2>&1
  done
  for variant in 1obs 8obs crop+1obs crop+8obs downscaled+1obs downscaled+8obs; do
    [ -f "$out/train/$variant/metrics.jsonl" ] && continue
    echo "train $variant"
    "$bin" train --dataset "$out/datasets/thread-needle" --policy-variant "$variant" --preset tiny \
      --steps 50 --checkpoint-every 50 --out "$out/train/$variant" > "$out/train/$variant.log" 2>&1
  done
  if [ ! -f "$out/eval/episodes.jsonl" ]; then
    echo "eval crop+8obs"
    "$bin" eval --checkpoint docs/results/cpu-protocol/weights/crop+8obs.safetensors --episodes 10 \
      --task-variants in-distribution,distractors,adverse,lighting --media 0 --out "$out/eval" \
      > "$out/eval.log" 2>&1
  fi
  echo "recorded $out"
}

compare() {
  "$repo/.deps/venv/bin/python" - "$1" "$2" <<'PY'
import json, os, sys
import pyarrow.parquet as pq

a_root, b_root = sys.argv[1:]
# Keys whose values differ between two builds of the same behaviour.
IGNORED = {"elapsed_s", "training_time_s", "wall_s", "steps_per_s", "rollouts_per_min", "rate",
           "created", "created_at", "started_at", "finished_at", "time", "timestamp_unix",
           "fovea_version", "git_commit", "commit", "binary", "host", "cpu", "threads",
           "peak_rss_mib", "peak_rss_bytes", "duration_s", "eta_s", "codebase_version_fovea",
           "wall_time_s", "peak_memory_bytes", "baseline_rss_bytes", "paused_s", "cpus"}

ROOTS = [os.path.normpath(a_root), os.path.normpath(b_root)]

def strip(value):
    if isinstance(value, dict):
        return {k: strip(v) for k, v in value.items() if k not in IGNORED}
    if isinstance(value, list):
        return [strip(v) for v in value]
    if isinstance(value, str):
        for root in ROOTS:  # each record names its own folder (a dataset's path)
            value = value.replace(root, "<record>")
        if value.startswith("/") or "fovea " in value:
            return "<path or version>"
    return value

def load_json_lines(path):
    rows = []
    for line in open(path):
        line = line.strip()
        if line:
            rows.append(strip(json.loads(line)))
    return rows

def files(root):
    found = set()
    for d, _, names in os.walk(root):
        for n in names:
            rel = os.path.relpath(os.path.join(d, n), root)
            if n.endswith(".log") or n == "latest":
                continue  # logs carry timings
            found.add(rel)
    return found

a_files, b_files = files(a_root), files(b_root)
problems = [f"only in {a_root}: {p}" for p in sorted(a_files - b_files)]
problems += [f"only in {b_root}: {p}" for p in sorted(b_files - a_files)]
compared = 0
for rel in sorted(a_files & b_files):
    a, b = os.path.join(a_root, rel), os.path.join(b_root, rel)
    if rel.endswith(".parquet"):
        ta, tb = pq.read_table(a), pq.read_table(b)
        same = ta.schema.remove_metadata() == tb.schema.remove_metadata() and ta.to_pylist() == tb.to_pylist()
        if same:
            meta_a = {k: v for k, v in (ta.schema.metadata or {}).items() if k != b"huggingface"}
            meta_b = {k: v for k, v in (tb.schema.metadata or {}).items() if k != b"huggingface"}
            same = meta_a == meta_b
    elif rel.endswith(".jsonl"):
        same = load_json_lines(a) == load_json_lines(b)
    elif rel.endswith(".json"):
        same = strip(json.load(open(a))) == strip(json.load(open(b)))
    else:
        same = open(a, "rb").read() == open(b, "rb").read()
    compared += 1
    if not same:
        problems.append(f"differs: {rel}")
for p in problems:
    print(p)
print(f"{compared} files compared, {len(problems)} differences")
sys.exit(1 if problems else 0)
PY
}

case ${1:-} in
  record) record "${2:?$usage}" "${3:?$usage}" ;;
  compare) compare "${2:?$usage}" "${3:?$usage}" ;;
  *) echo "$usage" >&2; exit 2 ;;
esac
