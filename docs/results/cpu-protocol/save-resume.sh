#!/usr/bin/env bash
# For a training that cannot end before the session does (README §4, amendment 4): its run
# folder (no checkpoints), its newest checkpoint (model, EMA, AdamW moments: what `--resume`
# reads) and the dataset's checksums go under runs/NAME/resume; commit runs/NAME, and run.sh on
# a fresh machine recollects the dataset, checks it against the checksums and resumes the
# training from that checkpoint, bit for bit the run it would have been.
#   docs/results/cpu-protocol/save-resume.sh NAME [WORK]      WORK defaults to work/
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
cd "$repo"
name=${1:?usage: save-resume.sh NAME [WORK]}
W=${2:-work}
here=docs/results/cpu-protocol
out=$W/final/$name
dest=$here/runs/$name
latest=$(cat "$out/checkpoints/latest" 2>/dev/null) ||
  { echo "save-resume: $out has no checkpoint yet (checkpoints/latest)" >&2; exit 1; }
ckpt=$out/checkpoints/$latest
[ -f "$ckpt/checkpoint.json" ] || { echo "save-resume: $ckpt is not a whole checkpoint" >&2; exit 1; }
step=$((10#$latest))
rm -rf "$dest/.resume-tmp"
mkdir -p "$dest/.resume-tmp"
cp -r "$ckpt" "$dest/.resume-tmp/$latest"
(cd "$W/tn200" && find . -type f | LC_ALL=C sort | xargs -d '\n' sha256sum) > "$dest/.resume-tmp/dataset.sha256"
tar -C "$out" --exclude=./checkpoints -cf - . | tar -C "$dest" -xf -
# The metrics up to the checkpoint only: the training has gone on since, and a resumed run
# rewrites what comes after (as `fovea train --resume` truncates its own).
python3 - "$dest/metrics.jsonl" "$step" <<'PY'
import json, os, sys
path, step = sys.argv[1], int(sys.argv[2])
kept = []
for line in open(path):
    try:
        if json.loads(line)["step"] <= step:
            kept.append(line if line.endswith("\n") else line + "\n")
    except (ValueError, KeyError):
        pass  # a line being written when the folder was copied
open(path + ".tmp", "w").write("".join(kept))
os.replace(path + ".tmp", path)
PY
rm -rf "$dest/resume"
mv "$dest/.resume-tmp" "$dest/resume"
echo "saved $name at step $step: $dest/resume ($(du -sh "$dest/resume" | cut -f1)); commit $dest"
