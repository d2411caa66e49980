#!/usr/bin/env bash
# Table 1's time per step (amendment 6): `fovea policy bench` of the six variants with the
# runs' model (cpu preset, batch 32, final-adaln head, 2 threads), per window and with strips
# of 8 (the UNet once per distinct frame, as the runs trained), in alternating rounds on an
# otherwise idle machine; appends one JSON line per measurement to OUT, which
# `fovea report --bench OUT` reads.
#   docs/results/cpu-protocol/table1.sh [ROUNDS] [OUT]   (defaults: 3, report/table1-bench.jsonl)
# Run it with nothing else on the machine (the protocol's trainings paused or done).
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)
cd "$repo"
here=docs/results/cpu-protocol
rounds=${1:-3}
out=${2:-$here/report/table1-bench.jsonl}
VARIANTS=(crop+8obs 8obs downscaled+8obs downscaled+1obs 1obs crop+1obs)
export FOVEA_KEEP_FREED_MEMORY=0 # the runs' allocator
fovea=$(scripts/build-release.sh)
mkdir -p "$(dirname "$out")"
for round in $(seq 1 "$rounds"); do
  # Alternate the order so that a drift of the machine falls on every variant alike.
  order=("${VARIANTS[@]}")
  [ $((round % 2)) -eq 0 ] && order=($(printf '%s\n' "${VARIANTS[@]}" | tac))
  for variant in "${order[@]}"; do
    for mode in window strips; do
      extra=()
      [ "$mode" = strips ] && extra=(--share-frames 8 --unet-batch-over-frames)
      line=$("$fovea" policy bench --preset cpu --policy-variant "$variant" --batch-size 32 --threads 2 \
        --head final-adaln --steps 5 --device cpu "${extra[@]}" | tail -1)
      echo "$line" >> "$out"
      echo "round $round/$rounds $variant $mode: $(echo "$line" | python3 -c 'import json,sys; print(round(json.load(sys.stdin)["ms_per_step"]), "ms/step")')"
    done
  done
done
echo "Table 1 bench: $out (fovea report --bench $out)"
