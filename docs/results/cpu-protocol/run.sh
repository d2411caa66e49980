#!/usr/bin/env bash
# The CPU protocol of README.md §4, end to end. Every step is resumable and skips what is
# done: rerun the same command after an interruption (a session's end, a reboot).
#   docs/results/cpu-protocol/run.sh [WORK]        WORK defaults to work/ (git-ignored)
# Steps: the 200-demonstration dataset; crop+8obs trained 30 000 steps; the execution choice
# on tuning seeds 500000..500099 ((a) 8 per chunk vs (b) 1 per chunk + ensembling m = 0.01,
# a tie goes to (a)); the learning curve (10k/20k/30k on 500000..500049); each run's last
# checkpoint on the first 200 published seeds of every task variant; 1obs, then crop+1obs,
# trained the same way; the final EMA weights of crop+8obs and 1obs as float16 files under
# weights/; the paired comparisons; the report; the run folders (no checkpoints) copied next
# to this script as soon as the run's evaluations are done (runs/NAME: what survives a fresh
# machine). A run whose folder is already under runs/ counts as done: on a fresh machine its
# checkpoints are gone, and the later steps read its committed evaluations instead. As soon as
# a run's training ends, its folder and its 30 000-step EMA as a float32 file
# (runs/NAME/ema-030000-f32.safetensors, the checkpoint's weights exactly) and as the published
# float16 file go under this folder too: commit them, and the evaluations can follow on a fresh
# machine, from the float32 file (README §4, amendment 2). A training that outlasts its session
# is continued on a fresh machine from the checkpoint save-resume.sh committed under
# runs/NAME/resume/, once the recollected dataset matches its checksums (amendment 4).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
cd "$repo"
W=${1:-work}
fovea=$(scripts/build-release.sh)
here=docs/results/cpu-protocol
data=$W/tn200

# train NAME VARIANT [extra flags]: the protocol's training, resumed when begun; the dataset is
# collected first when this machine lacks it (only a training reads it).
train() {
  local name=$1 variant=$2 out=$W/final/$1
  shift 2
  trained "$name" && return 0
  [ -f "$data/meta/info.json" ] ||
    "$fovea" collect scripted --episodes 200 --cameras zed_cam_left --out "$data"
  restore "$name"
  local args=(train --dataset "$data" --variant "$variant" --preset cpu --batch-size 32 --steps 30000
    --checkpoint-every 1000 --strip-length 8 --unet-batch-over-frames --validation-fraction 0.1
    --validate-every 1000 --seed 0 --threads 2 --out "$out" "$@")
  [ -f "$out/run.json" ] && args+=(--resume)
  "$fovea" "${args[@]}" 2>&1 | tee -a "$W/final/$name.log"
}

# restore NAME: where this machine lacks the run but an earlier session committed its newest
# checkpoint (save-resume.sh, amendment 4), the run folder and that checkpoint put back for
# --resume, once the dataset collected here is checked to be the one the run trained on.
restore() {
  local out=$W/final/$1 saved=$here/runs/$1/resume
  [ -d "$saved" ] && [ ! -f "$out/run.json" ] || return 0
  if ! (cd "$data" && sha256sum --quiet -c "$repo/$saved/dataset.sha256"); then
    echo "run.sh: $data differs from the dataset $1 trained on ($saved/dataset.sha256): resuming" \
      "would train on other data; recollect it with this commit's fovea, or delete $saved to" \
      "train $1 from the start" >&2
    exit 1
  fi
  mkdir -p "$out/checkpoints"
  tar -C "$here/runs/$1" --exclude=./resume --exclude='./eval' -cf - . | tar -C "$out" -xf -
  for c in "$saved"/0*/; do cp -r "$c" "$out/checkpoints/"; done
  echo "restored $1 from $saved"
}

success() { python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['aggregates'][0]['successes'])" "$1/summary.json"; }

# committed NAME: the run's folder (no checkpoints) is under runs/, its evaluations done.
committed() { [ -f "$here/runs/$1/eval/published/summary.json" ]; }
# run_dir NAME: where the run's evaluations are read from.
run_dir() { if committed "$1"; then echo "$here/runs/$1"; else echo "$W/final/$1"; fi; }
# keep NAME: the run folder without checkpoints, next to this script.
keep() {
  mkdir -p "$here/runs/$1"
  tar -C "$W/final/$1" --exclude=./checkpoints -cf - . | tar -C "$here/runs/$1" -xf -
}
# ema_file NAME: the run's 30 000-step EMA at float32, committed until its evaluations are done.
ema_file() { echo "$here/runs/$1/ema-030000-f32.safetensors"; }
# trained NAME: the run's 30 000 steps are done, on this machine or committed.
trained() { [ -d "$W/final/$1/checkpoints/030000" ] || [ -f "$(ema_file "$1")" ]; }
# weights_of NAME: what the run's evaluations load: its last checkpoint while this machine has
# it, else the float32 EMA file (a float32 file evaluates exactly as its checkpoint: test
# train_evaluate_and_report_from_the_command_line).
weights_of() {
  if [ -d "$W/final/$1/checkpoints/030000" ]; then echo "$W/final/$1/checkpoints/030000"; else ema_file "$1"; fi
}
# keep_trained NAME [VARIANT]: right after the training on this machine, the run folder and the
# float32 EMA under this folder, and, given VARIANT, the published float16 file. Nothing to do
# where the checkpoint is not here (trained in an earlier session, its files committed).
keep_trained() {
  [ -d "$W/final/$1/checkpoints/030000" ] || return 0
  keep "$1"
  [ -f "$(ema_file "$1")" ] ||
    "$fovea" policy export "$W/final/$1/checkpoints/030000" --dtype f32 --out "$(ema_file "$1")"
  # A committed resume checkpoint has served (git keeps it in the history).
  rm -rf "$here/runs/$1/resume"
  [ -n "${2:-}" ] || return 0
  mkdir -p "$here/weights"
  [ -f "$here/weights/$2.safetensors" ] ||
    "$fovea" policy export "$W/final/$1/checkpoints/030000" --out "$here/weights/$2.safetensors"
}

mkdir -p "$W/final"

# tuning NAME: the two execution candidates on tuning seeds 500000..500099.
tuning() {
  local ckpt
  ckpt=$(weights_of "$1")
  "$fovea" eval --checkpoint "$ckpt" --seeds 500000..500099 --variants in-distribution --threads 2 \
    --out "$W/final/$1/eval/tuning-a"
  "$fovea" eval --checkpoint "$ckpt" --seeds 500000..500099 --variants in-distribution --threads 2 \
    --execute 1 --temporal-ensemble 0.01 --out "$W/final/$1/eval/tuning-b"
}

# published NAME: the last checkpoint on the first 200 published seeds of every task variant,
# the same seeds and execution for every variant.
published() {
  "$fovea" eval --checkpoint "$(weights_of "$1")" --episodes 200 \
    --variants in-distribution,distractors,adverse,lighting --threads 2 --videos 1 \
    "${execution[@]}" --out "$W/final/$1/eval/published"
}

# publish NAME VARIANT: the published float16 file's rollouts on the curve's seeds next to the
# checkpoint's (what float16 costs).
publish() {
  "$fovea" eval --checkpoint "$here/weights/$2.safetensors" --seeds 500000..500049 \
    --variants in-distribution --threads 2 "${execution[@]}" --out "$W/final/$1/eval/float16-check"
}

if ! committed crop8obs; then
  # crop+8obs started before --head existed, with fovea's first head as the default: a resumed
  # run keeps its recorded head, so it needs no flag.
  train crop8obs crop+8obs
  keep_trained crop8obs crop+8obs
  tuning crop8obs
fi
# The execution choice, on the crop+8obs run's last checkpoint.
a=$(success "$(run_dir crop8obs)/eval/tuning-a")
b=$(success "$(run_dir crop8obs)/eval/tuning-b")
if [ "$b" -gt "$a" ]; then execution=(--execute 1 --temporal-ensemble 0.01); else execution=(); fi
echo "execution: (a) $a vs (b) $b successes of 100 → ${execution[*]:-8 per chunk}" | tee "$W/final/execution.txt"
cp "$W/final/execution.txt" "$here/runs/"

if ! committed crop8obs; then
  publish crop8obs crop+8obs
  published crop8obs
  # The learning curve.
  for step in 010000 020000 030000; do
    "$fovea" eval --checkpoint "$W/final/crop8obs/checkpoints/$step" --seeds 500000..500049 \
      --variants in-distribution --threads 2 "${execution[@]}" --out "$W/final/crop8obs/eval/curve-$step"
  done
  keep crop8obs
fi

# The trainings before the evaluations (README §4, amendment 3): a training needs the dataset
# and the cores undivided, an evaluation only the committed weights. 1obs first: the primary
# endpoint needs it (amendment 1). Only crop+8obs and 1obs publish float16 weights.
committed 1obs || { train 1obs 1obs --head final-adaln --time-scale 1000; keep_trained 1obs 1obs; }
committed crop1obs || { train crop1obs crop+1obs --head final-adaln --time-scale 1000; keep_trained crop1obs; }

if ! committed 1obs; then
  tuning 1obs
  published 1obs
  publish 1obs 1obs
  keep 1obs
  # Evaluated and kept: the float32 file has served (git keeps it in the history).
  rm -f "$(ema_file 1obs)"
fi
if ! committed crop1obs; then
  published crop1obs
  keep crop1obs
  rm -f "$(ema_file crop1obs)"
fi

# The endpoints (primary: distractors, crop+8obs vs 1obs).
mkdir -p "$here/comparisons"
for pair in "crop8obs 1obs" "crop8obs crop1obs" "crop1obs 1obs"; do
  set -- $pair
  "$fovea" compare "$(run_dir "$1")/eval/published" "$(run_dir "$2")/eval/published" \
    --json "$here/comparisons/$1-vs-$2.json" | tee "$here/comparisons/$1-vs-$2.txt"
done

"$fovea" report "$(run_dir crop8obs)" "$(run_dir crop1obs)" "$(run_dir 1obs)" --out "$here/report"
echo "done: $here (report/, comparisons/, runs/, weights/)"

# Amendment 5 (exploratory, after the endpoints): both runs with execution (b) on the 200
# published distractor seeds, from the published float16 files, and two uncorrected paired
# comparisons: the same execution (b) for both, and each at the candidate its tuning favours.
for pair in "1obs 1obs" "crop8obs crop+8obs"; do
  set -- $pair
  kept=$here/runs/$1/eval/exploratory-distractors-b
  [ -f "$kept/summary.json" ] && continue
  "$fovea" eval --checkpoint "$here/weights/$2.safetensors" --episodes 200 --variants distractors \
    --threads 2 --execute 1 --temporal-ensemble 0.01 --out "$W/final/$1/eval/exploratory-distractors-b"
  mkdir -p "$kept"
  cp -r "$W/final/$1/eval/exploratory-distractors-b/." "$kept/"
done
b_of() { echo "$here/runs/$1/eval/exploratory-distractors-b"; }
"$fovea" compare "$(b_of crop8obs)" "$(b_of 1obs)" --json "$here/comparisons/exploratory-crop8obs-b-vs-1obs-b.json" |
  tee "$here/comparisons/exploratory-crop8obs-b-vs-1obs-b.txt"
# 1obs (b) as A: compare lists A's task variants, and it has distractors only.
"$fovea" compare "$(b_of 1obs)" "$here/runs/crop8obs/eval/published" \
  --json "$here/comparisons/exploratory-1obs-b-vs-crop8obs-a.json" |
  tee "$here/comparisons/exploratory-1obs-b-vs-crop8obs-a.txt"
echo "done: amendment 5's exploratory comparisons in $here/comparisons/"
