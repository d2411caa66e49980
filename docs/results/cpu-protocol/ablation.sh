#!/usr/bin/env bash
# Amendment 6 of README.md §4, the whole ablation: six runs trained one at a time, each
# checked against the run it retrains, resumable across sessions. Every step skips what is done:
# rerun the same command after an interruption.
#   docs/results/cpu-protocol/ablation.sh [WORK]          train the next run (WORK: work/)
#   docs/results/cpu-protocol/ablation.sh save NAME [WORK] before a session ends: commit
#       runs/NAME/resume/ (the newest checkpoint, the run folder, the dataset's checksums, and
#       the EMA of the evaluation's checkpoints reached: resume/curve/STEP, restored to
#       NAME/curve/; of a published run, the EMAs only, which its evaluation reads)
#   docs/results/cpu-protocol/ablation.sh check NAME [WORK] the reproducibility check alone
#   docs/results/cpu-protocol/ablation.sh evaluate NAME [WORK] the binary check, the curves and
#       the published evaluation of a trained run (done after each training; resumable; where
#       the binary check does not match, the training goes on and the evaluation waits)
# Once all six are evaluated: the primary endpoints (fovea endpoints endpoints.toml) and every
# pair of the six (fovea compare) into comparisons/amendment6/, the report (Figures 8 and 9,
# Table 1) into report/.
# Runs live in WORK/ablation/NAME (log WORK/ablation/NAME.log; the script's PID in
# WORK/ablation/run.pid for hold.sh). The earlier runs' committed files are read from git
# at REF, the tree before the amendment, so that nothing here overwrites what they published
# until a run is trained.
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
cd "$repo"
here=docs/results/cpu-protocol
REF=38dedbd
# The dataset the earlier runs trained on: its checksums, as amendment 4 committed them.
DATASET_SUMS="f2b5915^:$here/runs/crop1obs/resume/dataset.sha256"
# The float32 EMA files of the runs that kept one (amendment 2), before they left the tree.
declare -A KEPT_EMA=(
  [1obs]="0f546f0^:$here/runs/1obs/ema-030000-f32.safetensors"
  [crop1obs]="6f4e2d3^:$here/runs/crop1obs/ema-030000-f32.safetensors"
)
# The runs in the amendment's order: NAME VARIANT.
RUNS=("crop8obs crop+8obs" "8obs 8obs" "downscaled8obs downscaled+8obs" "downscaled1obs downscaled+1obs"
  "1obs 1obs" "crop1obs crop+1obs")
# The checkpoints of the learning curves besides the last (amendment 6).
CURVE_CHECKPOINTS=(005000 010000 020000)
# Every checkpoint an evaluation reads: the curve's and the last.
EVAL_CHECKPOINTS=("${CURVE_CHECKPOINTS[@]}" 030000)
# The allocator of the earlier runs (their peak RSS is comparable only so).
export FOVEA_KEEP_FREED_MEMORY=0
# Amendment 6b: AVX2 kernels on every machine, the instruction set the amendment's runs and
# evaluations began on, so that an AVX-512 host trains bit for bit what an AVX2 one does (fovea
# caps ATen's, oneDNN's and MKL's dispatch there: fovea_policy::machine::kernel_caps); on an
# AVX2 host it sets nothing (amendment 6c: MKL_CBWR would change the rollouts).
export FOVEA_CPU_KERNELS=avx2
# Caps exported by hand (as before fovea set them) would stay beside fovea's: on an AVX2 host,
# MKL_CBWR would change the rollouts (amendment 6c).
unset ATEN_CPU_CAPABILITY ONEDNN_MAX_CPU_ISA MKL_ENABLE_INSTRUCTIONS MKL_CBWR

mode=train
case ${1:-} in save | check | evaluate) mode=$1; name=${2:?usage: ablation.sh $1 NAME [WORK]}; shift 2 ;; esac
W=${1:-work}
A=$W/ablation
data=$W/tn200
mkdir -p "$A"

# check_dataset: the dataset on this machine is the one the earlier runs trained on.
check_dataset() {
  git show "$DATASET_SUMS" > "$A/dataset.sha256"
  (cd "$data" && sha256sum --quiet -c "$repo/$A/dataset.sha256") || {
    echo "ablation.sh: $data differs from the dataset of the earlier runs ($DATASET_SUMS);" \
      "recollect it with this commit's fovea (fovea collect scripted --episodes 200" \
      "--cameras zed_cam_left --out $data, after removing it: ablation.sh does so when $data is absent)" >&2
    exit 1
  }
}

# check NAME [REV [strict]]: every logged loss of the run so far equals the committed run's at
# REV (REF: the tree before the amendment), bit for bit; nothing to compare for a new variant.
# Prints how many lines agree. Strict: a difference from the first logged step exits 2. Amendment 6a: where
# the first logged step already differs, the machine is another CPU model than the committed
# run's (libtorch's kernels differ), and the retrained run is a new run of the same
# configuration: said, written to NAME.reproduction, not an error; a difference after an
# agreeing start is one.
check() {
  local name=$1 out=$A/$1 rev=${2:-$REF}
  git cat-file -e "$rev:$here/runs/$name/metrics.jsonl" 2>/dev/null || {
    echo "check $name: a new run, nothing to reproduce"
    return 0
  }
  git show "$rev:$here/runs/$name/metrics.jsonl" > "$A/$name.reference-metrics.jsonl"
  python3 - "$A/$name.reference-metrics.jsonl" "$out/metrics.jsonl" "$name" ${3:-} <<'PY'
import json, sys
ref_path, new_path, name = sys.argv[1:4]
strict = sys.argv[4:] == ["strict"]
fields = ["loss", "flow_loss", "gaze_loss", "grad_norm", "lr", "val_loss", "val_flow_loss"]
def read(path):
    rows = {}
    for line in open(path):
        try:
            m = json.loads(line)
        except ValueError:
            continue  # a line being written
        rows[m["step"]] = m
    return rows
ref, new = read(ref_path), read(new_path)
steps = sorted(set(ref) & set(new))
bad = [(s, f, ref[s].get(f), new[s].get(f)) for s in steps for f in fields if ref[s].get(f) != new[s].get(f)]
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "unknown")
if bad and bad[0][0] == steps[0] and strict:
    s, f, a, b = bad[0]
    print(f"check {name}: differs from the published run from its first logged step: step {s} {f} "
          f"{b!r} against {a!r}")
    sys.exit(2)
if bad and bad[0][0] == steps[0]:
    s, f, a, b = bad[0]
    note = (f"check {name}: another CPU model than the committed run's ({cpu} here): step {s} {f} "
            f"{b!r} against {a!r}; a new run of the same configuration (amendment 6a)")
    print(note)
    open(new_path.rsplit("/", 2)[0] + f"/{name}.reproduction", "w").write(note + "\n")
    sys.exit(0)
if bad:
    for s, f, a, b in bad[:10]:
        print(f"check {name}: step {s} {f}: committed {a!r}, retrained {b!r}", file=sys.stderr)
    print(f"check {name}: {len(bad)} values differ over {len(steps)} logged steps: stop and find out why"
          " (README §4, amendment 6)", file=sys.stderr)
    sys.exit(1)
print(f"check {name}: {len(steps)} logged steps (up to step {steps[-1] if steps else 0}), every loss bit for bit")
PY
}

# check_ema NAME: the retrained 30 000-step EMA equals the float32 file the run kept, if any.
check_ema() {
  local name=$1 kept=${KEPT_EMA[$1]:-}
  [ -n "$kept" ] || return 0
  # Amendment 6a: a run of another CPU model than the committed one's differs from its first
  # step, so its EMA cannot equal the kept file.
  if [ -f "$A/$name.reproduction" ]; then
    echo "check $name: a new run of the same configuration (amendment 6a): its EMA is not the kept file's"
    return 0
  fi
  git show "$kept" > "$A/$name.kept-ema.safetensors"
  "$fovea" policy export "$A/$name/checkpoints/030000" --dtype f32 --out "$A/$name.retrained-ema.safetensors"
  cmp "$A/$name.kept-ema.safetensors" "$A/$name.retrained-ema.safetensors" || {
    echo "ablation.sh: $name's retrained EMA differs from the one it kept ($kept)" >&2
    exit 1
  }
  echo "check $name: the 30 000-step EMA equals the kept float32 file, byte for byte"
}

# restore_curve NAME: the saved EMAs of the evaluation's checkpoints, where this machine lacks
# them (no dataset needed).
restore_curve() {
  local out=$A/$1 saved=$here/runs/$1/resume/curve
  [ -d "$saved" ] && [ ! -d "$out/curve" ] || return 0
  mkdir -p "$out"
  rm -rf "$out/curve.tmp"
  cp -r "$saved" "$out/curve.tmp"
  mv "$out/curve.tmp" "$out/curve"
  echo "restored $1's evaluation EMAs from $saved"
}

# restore NAME: where this machine lacks the run but a session committed its checkpoint.
restore() {
  local out=$A/$1 saved=$here/runs/$1/resume
  restore_curve "$1"
  [ -f "$saved/run/run.json" ] && [ ! -f "$out/run.json" ] || return 0
  (cd "$data" && sha256sum --quiet -c "$repo/$saved/dataset.sha256") || {
    echo "ablation.sh: $data differs from the dataset $1 trained on ($saved/dataset.sha256)" >&2
    exit 1
  }
  # Into a folder beside it, renamed when whole: an interrupted copy leaves no run.json that
  # a rerun would take for a restored run.
  local c tmp=$out.restoring
  rm -rf "$tmp"
  mkdir -p "$tmp/checkpoints"
  for c in "$saved"/0*/; do cp -r "$c" "$tmp/checkpoints/"; done
  basename "$(ls -d "$saved"/0*/ | tail -1)" > "$tmp/checkpoints/latest"
  cp -r "$saved/run/." "$tmp/"
  [ -d "$out/curve" ] && mv "$out/curve" "$tmp/curve"
  rm -rf "$out"
  mv "$tmp" "$out"
  echo "restored $1 from $saved"
}

# save NAME: the newest checkpoint, the run folder and the dataset's checksums under
# runs/NAME/resume/ (the run's published files stay as they are until it is trained); of a
# trained and settled run (published from this training, or reproduced), the evaluation's
# EMAs only.
save() {
  local out=$A/$1 dest=$here/runs/$1/resume latest ckpt step
  rm -rf "$dest.tmp"
  mkdir -p "$dest.tmp"
  if [ ! -f "$out/checkpoints/030000/checkpoint.json" ] || ! settled "$1"; then
    latest=$(cat "$out/checkpoints/latest" 2>/dev/null) || { echo "save: $out has no checkpoint yet" >&2; exit 1; }
    ckpt=$out/checkpoints/$latest
    [ -f "$ckpt/checkpoint.json" ] || { echo "save: $ckpt is not a whole checkpoint" >&2; exit 1; }
    step=$((10#$latest))
    mkdir -p "$dest.tmp/run"
    cp -r "$ckpt" "$dest.tmp/$latest"
    (cd "$data" && find . -type f | LC_ALL=C sort | xargs -d '\n' sha256sum) > "$dest.tmp/dataset.sha256"
    tar -C "$out" --exclude=./checkpoints --exclude=./curve -cf - . | tar -C "$dest.tmp/run" -xf -
  fi
  # The EMA of the evaluation's checkpoints so far (checkpoint.json + ema.safetensors, all
  # an evaluation reads), from this machine or from an earlier save, so that a later machine
  # evaluates them: those that an evaluation still to do reads, or all where a published run's
  # retraining is not the published run (amendment 6b: its evaluations will be redone).
  local every=
  if published "$1" && [ -f "$out/metrics.jsonl" ] && ! check "$1" HEAD strict > /dev/null 2>&1; then every=1; fi
  for c in "${EVAL_CHECKPOINTS[@]}"; do
    [ -n "$every" ] || needs_ema "$1" "$c" || continue
    mkdir -p "$dest.tmp/curve"
    if [ -f "$out/checkpoints/$c/ema.safetensors" ]; then
      mkdir -p "$dest.tmp/curve/$c"
      cp "$out/checkpoints/$c/checkpoint.json" "$out/checkpoints/$c/ema.safetensors" "$dest.tmp/curve/$c/"
    elif [ -f "$out/curve/$c/ema.safetensors" ]; then # restored from an earlier save
      cp -r "$out/curve/$c" "$dest.tmp/curve/"
    elif [ -d "$dest/curve/$c" ]; then
      cp -r "$dest/curve/$c" "$dest.tmp/curve/"
    fi
  done
  # The metrics up to the checkpoint only: a resumed run rewrites what comes after.
  [ -z "${step:-}" ] || python3 - "$dest.tmp/run/metrics.jsonl" "$step" <<'PY'
import json, os, sys
path, step = sys.argv[1], int(sys.argv[2])
kept = []
for line in open(path):
    try:
        if json.loads(line)["step"] <= step:
            kept.append(line if line.endswith("\n") else line + "\n")
    except (ValueError, KeyError):
        pass
open(path + ".tmp", "w").write("".join(kept))
os.replace(path + ".tmp", path)
PY
  rm -rf "$dest"
  mv "$dest.tmp" "$dest"
  echo "saved $1 at step ${step:-30000, its evaluation EMAs}: $dest ($(du -sh "$dest" | cut -f1)); commit it"
}

# check_rollouts OUT [VAR=VALUE...]: the binary check's evaluation into OUT, with VARs set.
check_rollouts() {
  local out=$1
  shift
  env "$@" "$fovea" eval --checkpoint "$here/weights/crop+8obs.safetensors" --seeds 700000..700009 \
    --task-variants in-distribution,distractors,adverse --media 0 --videos 0 --out "$out" > "$out.log" 2>&1 ||
    { echo "ablation.sh: the binary check failed to run (log $out.log)" >&2; exit 1; }
}

# same_rollouts DIR DIR: the two evaluations' records are equal byte for byte.
same_rollouts() {
  cmp -s <(LC_ALL=C sort "$1/episodes.jsonl") <(LC_ALL=C sort "$2/episodes.jsonl")
}

# binary_check: this binary's rollouts of the fixed evaluation equal the first binary's
# (binary-check/, committed by the first binary that ran it), byte for byte; once per
# invocation. Sets EVAL_ENV, what the evaluations run with besides the script's environment:
# nothing, or on an AVX-512 host whose capped rollouts differ, ATen's, oneDNN's and MKL's caps
# without MKL_CBWR where those match (amendment 6c: MKL_CBWR changes an AVX2 host's
# rollouts). Returns 1 where nothing matches: no evaluation by this binary on this host would
# be comparable with the earlier ones, and they wait for a host where it does.
EVAL_ENV=()
binary_checked=
binary_check() {
  case $binary_checked in ok) return 0 ;; differs) return 1 ;; esac
  local out cpu ref
  out=$A/binary-check/$commit
  mkdir -p "$A/binary-check"
  # Afresh: fovea eval would resume a folder of an earlier invocation (of a -dirty binary of the
  # same name, or on another host) and keep its records.
  rm -rf "$out" "$out.log" "$out-without-cbwr" "$out-without-cbwr.log"
  check_rollouts "$out"
  # One reference per CPU model and instruction set libtorch dispatches on (amendments 6a, 6b):
  # the kernels, so the rollouts, depend on both; the evaluation records them.
  cpu=$(python3 -c "import json,sys; p=json.load(open(sys.argv[1]))['produced_by'][-1]; print(p['cpu'] + '-' + p['isa'])" \
    "$out/eval.json" | tr -c 'A-Za-z0-9\n' - | tr A-Z a-z) || exit 1
  ref=$here/binary-check/$cpu
  if [ ! -f "$ref/episodes.jsonl" ]; then
    mkdir -p "$ref" || exit 1
    cp "$out"/{eval.json,episodes.jsonl,summary.json} "$ref/" || exit 1
    echo "binary check: the first binary ($commit) on this CPU model; commit $ref"
    binary_checked=ok
    return 0
  fi
  if same_rollouts "$ref" "$out"; then
    echo "binary check: $commit rolls out what the first binary did on $cpu, byte for byte"
    binary_checked=ok
    return 0
  fi
  echo "binary check: $commit rolls out otherwise than the first binary on $cpu ($ref)" >&2
  local flags loose=(-u MKL_CBWR FOVEA_CPU_KERNELS=native ATEN_CPU_CAPABILITY=avx2
    ONEDNN_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2)
  flags=$(grep -m1 '^flags' /proc/cpuinfo)
  if [ "${FOVEA_CPU_KERNELS:-}" = avx2 ] && [[ " $flags " == *" avx512f "* ]]; then
    check_rollouts "$out-without-cbwr" "${loose[@]}"
    if same_rollouts "$ref" "$out-without-cbwr"; then
      echo "binary check: with the AVX2 caps other than MKL_CBWR, $commit rolls out what the first binary" \
        "did on $cpu, byte for byte: the evaluations run so (${loose[*]}; amendment 6c)"
      EVAL_ENV=("${loose[@]}")
      binary_checked=ok
      return 0
    fi
    echo "binary check: without MKL_CBWR too ($out-without-cbwr)" >&2
  fi
  echo "ablation.sh: no evaluation by $commit on this host would be comparable with the earlier" \
    "ones: they wait for a host whose binary check matches (or redo every evaluation of" \
    "amendment 6 with this binary); a training invocation trains on without evaluating" >&2
  binary_checked=differs
  return 1
}

# evaluate NAME: after the binary check (the caller's), the learning curve (the EMA at each curve step on the
# curve seeds: eval/curve-STEP) and the published evaluation of the last checkpoint
# (eval/published); earlier evaluations of those names move to eval/superseded-NAME. Resumes
# by rerunning; needs the run's checkpoints on this machine (or its saved EMAs) for the
# evaluations not yet done; once all are, the saved EMAs leave the tree.
evaluate() {
  local name=$1 out=$A/$1 evals=$here/runs/$1/eval step dest
  evaluable "$name" ||
    { echo "ablation.sh: $name lacks a checkpoint its evaluation needs (rerun ablation.sh: it retrains the run)" >&2; exit 1; }
  for step in "${EVAL_CHECKPOINTS[@]}"; do
    dest=$evals/curve-$step
    supersede "$dest" '"seeds": "600000..600049"'
    curve_done "$name" "$step" && continue
    env "${EVAL_ENV[@]}" "$fovea" eval --checkpoint "$(ema_of "$name" "$step")" --seeds 600000..600049 \
      --task-variants in-distribution,distractors,adverse --media 2 --videos 0 --out "$dest"
  done
  dest=$evals/published
  supersede "$dest" '"batching": "per-rollout"'
  # (A run evaluated already needs, and may have, no EMA: its evaluation is not redone.)
  evaluated "$name" || env "${EVAL_ENV[@]}" "$fovea" eval --checkpoint "$(ema_of "$name" 030000)" --episodes 200 \
    --task-variants in-distribution,distractors,adverse,lighting --media 2 --videos 2 --out "$dest"
  git rm -rqf --ignore-unmatch "$here/runs/$name/resume"
  rm -rf "$here/runs/$name/resume"
  echo "evaluated $name: $evals (commit it)"
}

# ema_of NAME STEP: the folder holding the run's EMA at STEP on this machine (its checkpoint,
# or the EMA a session saved); fails where there is none.
ema_of() {
  local ckpt=$A/$1/checkpoints/$2
  [ -f "$ckpt/ema.safetensors" ] || ckpt=$A/$1/curve/$2
  [ -f "$ckpt/ema.safetensors" ] && echo "$ckpt"
}

# curve_done NAME STEP: the run's learning-curve evaluation at STEP is complete and this
# amendment's (a whole folder has its summary.json; the curve seeds).
curve_done() {
  local dir=$here/runs/$1/eval/curve-$2
  [ -f "$dir/summary.json" ] && grep -qF '"seeds": "600000..600049"' "$dir/eval.json"
}

# needs_ema NAME STEP: an evaluation still to do reads the EMA at STEP (the last step's also
# feeds the published evaluation).
needs_ema() {
  ! curve_done "$1" "$2" || { [ "$2" = 030000 ] && ! evaluated "$1"; }
}

# evaluable NAME: every checkpoint the evaluations still to do read is on this machine.
evaluable() {
  local step
  for step in "${EVAL_CHECKPOINTS[@]}"; do
    needs_ema "$1" "$step" || continue
    ema_of "$1" "$step" > /dev/null || return 1
  done
}

# evaluated NAME: the run's published evaluation is this amendment's and complete.
evaluated() {
  grep -qF '"batching": "per-rollout"' "$here/runs/$1/eval/published/eval.json" 2>/dev/null &&
    [ -f "$here/runs/$1/eval/published/summary.json" ]
}

# supersede DIR MARK: DIR, if it holds an evaluation made before this amendment (its eval.json
# lacks MARK), moves to eval/superseded-NAME.
supersede() {
  local dir=$1 mark=$2
  [ -f "$dir/eval.json" ] && ! grep -qF "$mark" "$dir/eval.json" || return 0
  retire "$dir"
}

# retire DIR: DIR (an evaluation folder, committed or not) moves to eval/superseded-NAME, or
# superseded-NAME-2, -3, … where that is taken.
retire() {
  local dir=$1 to k=2
  to=$(dirname "$dir")/superseded-$(basename "$dir")
  while [ -e "$to" ]; do to=$(dirname "$dir")/superseded-$(basename "$dir")-$k; k=$((k + 1)); done
  git mv "$dir" "$to" 2>/dev/null || mv "$dir" "$to"
  echo "moved $dir to $to"
}


# trained NAME: its 30 000 steps are done on this machine, or its training is committed (the
# run folder holds the amendment's summary, which records training_time_s).
trained() {
  [ -d "$A/$1/checkpoints/030000" ] || published "$1"
}

# publish NAME VARIANT: after the training, the checks, and the run's published files: its
# configuration, every logged step, amendment 6a's note where it is a new run of the
# configuration, float16 weights of the new variants; the resume checkpoint of earlier
# sessions leaves the tree; the summary (with training_time_s, which `published` looks for)
# comes last, so that a rerun after an interruption publishes again.
publish() {
  local name=$1 variant=$2 out=$A/$1
  check "$name"
  check_ema "$name"
  mkdir -p "$here/runs/$name"
  cp "$out"/{run.json,metrics.jsonl} "$here/runs/$name/"
  if [ -f "$A/$name.reproduction" ]; then cp "$A/$name.reproduction" "$here/runs/$name/reproduction.txt"; fi
  case $name in 8obs | downscaled8obs)
    "$fovea" policy export "$out/checkpoints/030000" --dtype f16 --out "$here/weights/$variant.safetensors" ;;
  esac
  git rm -rqf --ignore-unmatch "$here/runs/$name/resume"
  rm -rf "$here/runs/$name/resume"
  cp "$out/summary.json" "$here/runs/$name/summary.json.tmp"
  mv "$here/runs/$name/summary.json.tmp" "$here/runs/$name/summary.json"
  echo "trained $name: $out"
}

# reproduce NAME VARIANT: after retraining a published run (its checkpoints lost with a
# machine). Where every logged loss equals the published run's bit for bit (and, for the new
# variants, its float16 export the published weights byte for byte), the retraining is the
# published run: retraining.txt records it, the published files stay. Where the two differ
# from the first logged step, the machine dispatches another instruction set (amendment 6b):
# the retraining is a new run of the configuration and replaces the published one, whose
# evaluations move to eval/superseded-NAME (its files stay in git's history). A difference
# after an agreeing start stops the script.
reproduce() {
  local name=$1 variant=$2 out=$A/$1 report rc=0 dir
  report=$(check "$name" HEAD strict) || rc=$?
  case $rc in
    0) ;;
    2)
      python3 - "$here/runs/$name/summary.json" "$out/summary.json" "$report" > "$A/$name.reproduction" <<'PY'
import json, sys
def isa(path):
    return ", ".join(f"{c['cpu']} {c.get('isa', '?')}" for c in json.load(open(path))["cpus"])
print(f"{sys.argv[3]}: the published run trained on {isa(sys.argv[1])}, this one on {isa(sys.argv[2])}; "
      "a new run of the same configuration, which replaces the published one (amendment 6b)")
PY
      cat "$A/$name.reproduction"
      for dir in "$here/runs/$name"/eval/curve-* "$here/runs/$name/eval/published"; do
        [ -d "$dir" ] && retire "$dir"
      done
      git rm -qf --ignore-unmatch "$here/runs/$name/summary.json"
      rm -f "$here/runs/$name/summary.json"
      publish "$name" "$variant"
      touch "$A/$name.reproduced"
      return 0 ;;
    *) exit 1 ;;
  esac
  case $name in 8obs | downscaled8obs)
    "$fovea" policy export "$out/checkpoints/030000" --dtype f16 --out "$A/$name.retrained-f16.safetensors"
    same_weights "$A/$name.retrained-f16.safetensors" "$here/weights/$variant.safetensors" || {
      echo "ablation.sh: $name's retrained weights differ from weights/$variant.safetensors" >&2
      exit 1
    }
    report+="; its float16 export equals weights/$variant.safetensors byte for byte but for the training's time and memory in the header" ;;
  esac
  python3 - "$out/summary.json" "$report" > "$here/runs/$name/retraining.txt.tmp" <<'PY'
import json, sys
s, report = json.load(open(sys.argv[1])), sys.argv[2]
cpus = ", ".join(f"{c['cpu']} ({c.get('isa', '?')}) from step {c['from_step']}" for c in s["cpus"])
print(f"Retrained from step 0 on a new machine (the published run's checkpoints were lost with the"
      f" old one): {report}. Training time {s['training_time_s']:.0f} s ({s['steps_per_s']:.2f} steps/s),"
      f" paused {s['paused_s']:.0f} s, peak {s['peak_memory_bytes'] / 2**30:.2f} GiB; CPUs: {cpus}.")
PY
  mv "$here/runs/$name/retraining.txt.tmp" "$here/runs/$name/retraining.txt"
  touch "$A/$name.reproduced"
  echo "reproduced $name: $(cat "$here/runs/$name/retraining.txt")"
}

# same_weights A B: two safetensors exports hold the same tensors byte for byte and the same
# metadata but for what the training's machine measured (elapsed_s, paused_s,
# peak_memory_bytes, cpus): a retraining cannot reproduce its time.
same_weights() {
  python3 - "$1" "$2" <<'PY'
import json, struct, sys
def parts(path):
    raw = open(path, "rb").read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    metadata = header.pop("__metadata__", {})  # every key compared, "fovea" parsed
    fovea = json.loads(metadata.pop("fovea", "{}"))
    for key in ("elapsed_s", "paused_s", "peak_memory_bytes", "cpus"):
        fovea.get("checkpoint", {}).pop(key, None)
    return header, metadata, fovea, raw[8 + n:]
sys.exit(0 if parts(sys.argv[1]) == parts(sys.argv[2]) else 1)
PY
}

# published NAME: the run's committed summary is its amendment-6 training's.
published() {
  python3 -c "import json,sys; sys.exit(0 if 'training_time_s' in json.load(open(sys.argv[1])) else 1)" \
    "$here/runs/$1/summary.json" 2>/dev/null
}

# settled NAME: the run trained here is the one its folder publishes (published from this
# training, or a retraining that reproduce found to be the published run).
settled() {
  published "$1" && { [ -f "$A/$1.reproduced" ] || cmp -s "$A/$1/summary.json" "$here/runs/$1/summary.json"; }
}

# save and check need no binary (and save must not wait for a build at a session's end).
case $mode in
  save) save "$name"; exit 0 ;;
  check) check "$name"; exit 0 ;;
esac
# One binary for the whole invocation: a copy in a folder named by its commit (still called
# fovea, which hold.sh looks for), so that a build made while this runs cannot change what the
# later steps train or evaluate with.
built=$(scripts/build-release.sh)
commit=$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- crates build Cargo.toml Cargo.lock || echo -dirty)
mkdir -p "$A/bin/$commit"
fovea=$A/bin/$commit/fovea
[ -x "$fovea" ] && [ "${commit%-dirty}" = "$commit" ] || { cp "$built" "$fovea.tmp" && mv "$fovea.tmp" "$fovea"; }
case $mode in evaluate) binary_check || exit 1; evaluate "$name"; exit 0 ;; esac
echo $$ > "$A/run.pid"

# Runs trained but not evaluated by this invocation (its binary check did not match).
deferred=()

for run in "${RUNS[@]}"; do
  set -- $run
  name=$1 variant=$2 out=$A/$1
  if trained "$name"; then
    if ! published "$name"; then
      publish "$name" "$variant"
    elif [ -f "$out/checkpoints/030000/checkpoint.json" ] && ! settled "$name"; then
      reproduce "$name" "$variant" # a published run retrained on this machine
    fi
    # Trained here or committed: evaluated unless its published evaluation is this amendment's.
    evaluated "$name" && continue
    restore_curve "$name"
    if evaluable "$name"; then
      if binary_check; then evaluate "$name"; else deferred+=("$name"); fi
      continue
    fi
    # Published, not evaluated, and the checkpoints it needs are neither here nor saved (a new
    # machine): retrained, as the issue has runs whose checkpoints are gone retrained.
    echo "$name: published, but its evaluation's checkpoints are not on this machine: retraining it"
  fi
  # Collected beside and renamed when whole: an interrupted collection leaves no dataset.
  if [ ! -f "$data/meta/info.json" ]; then
    rm -rf "$data.collecting"
    "$fovea" collect scripted --episodes 200 --cameras zed_cam_left --out "$data.collecting"
    mv "$data.collecting" "$data"
  fi
  check_dataset
  restore "$name"
  args=(train --dataset "$data" --variant "$variant" --preset cpu --batch-size 32 --steps 30000
    --checkpoint-every 1000 --strip-length 8 --unet-batch-over-frames --validation-fraction 0.1
    --validate-every 1000 --seed 0 --threads 2 --head final-adaln --time-scale 1000 --out "$out"
    --keep-every 5000) # the curve's checkpoints (and 15 000, 25 000) stay, with the newest
  [ -f "$out/run.json" ] && args+=(--resume)
  "$fovea" "${args[@]}" 2>&1 | tee -a "$A/$name.log"
  if published "$name"; then reproduce "$name" "$variant"; else publish "$name" "$variant"; fi
  if binary_check; then evaluate "$name"; else deferred+=("$name"); fi
done
if [ ${#deferred[@]} -gt 0 ]; then
  echo "ablation.sh: trained, not evaluated on this host: ${deferred[*]}; save each trained here" \
    "(ablation.sh save NAME) for a host whose binary check matches (one whose evaluation EMAs" \
    "came from its committed resume/ keeps them there)"
  exit 0
fi
echo "every run of amendment 6 is trained and evaluated"
# The primary endpoints (endpoints.toml, registered before these results), the secondary
# comparisons (every pair of the six on the published seeds; §5's stay in comparisons/), and
# the report: Figures 8 and 9 and Table 1 from the six run folders (Table 1's time per step
# from table1.sh's measurements on the idle machine, when they exist).
cmp_dir=$here/comparisons/amendment6
mkdir -p "$cmp_dir"
"$fovea" endpoints "$here/endpoints.toml" --json "$cmp_dir/endpoints.json" | tee "$cmp_dir/endpoints.txt"
names=()
for run in "${RUNS[@]}"; do names+=("${run%% *}"); done
for i in "${!names[@]}"; do
  for j in "${!names[@]}"; do
    [ "$i" -lt "$j" ] || continue
    a=${names[$i]} b=${names[$j]}
    "$fovea" compare "$here/runs/$a/eval/published" "$here/runs/$b/eval/published" \
      --json "$cmp_dir/$a-vs-$b.json" > "$cmp_dir/$a-vs-$b.txt"
  done
done
bench=$here/report/table1-bench.jsonl
[ -f "$bench" ] || echo "ablation.sh: $bench is missing: run table1.sh with nothing else on the machine" >&2
"$fovea" report "${names[@]/#/$here/runs/}" $([ -f "$bench" ] && echo --bench "$bench") --out "$here/report"
echo "amendment 6 is done: commit $here"
