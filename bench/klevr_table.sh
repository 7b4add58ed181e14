#!/usr/bin/env bash
# bench/klevr_table.sh - the seed report's experiment table on a KLEVR scene:
# trains configs/klevr_exp1..4.txt on the same scene, renders and scores every
# EVERY-th test view, and prints the markdown table (setting | PSNR | SSIM | LPIPS).
#
#   bash bench/klevr_table.sh                 # a KLEVR synth scene at the real poses
#   DATA=path/to/klevr_scene bash bench/klevr_table.sh
#   SECONDS_PER_RUN=3600 SIZE=128 bash bench/klevr_table.sh
#
# Without DATA it renders clnerf's synth scene at the poses, intrinsics and split
# ids of ../shared/data/klevr/metadata.json (images are not shared), at SIZE px.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
OUT=${OUT:-runs/klevr_table}
SECONDS_PER_RUN=${SECONDS_PER_RUN:-600}
SIZE=${SIZE:-64}
EVERY=${EVERY:-8}
EXTRA=${EXTRA:-}
mkdir -p "$OUT"
if [ -z "${DATA:-}" ]; then
  DATA=$OUT/scene
  if [ ! -f "$DATA/metadata.json" ]; then
    "$BIN" synth --out "$DATA" --format klevr --cameras ../shared/data/klevr/metadata.json --size "$SIZE"
  fi
fi
runs=()
for i in 1 2 3 4; do
  run=$OUT/exp$i
  if [ ! -f "$run/eval.json" ]; then
    rm -rf "$run"
    "$BIN" train --config configs/klevr_exp$i.txt --data "$DATA" --out "$run" \
        --time-limit "$SECONDS_PER_RUN" --i_weights 100000000 $EXTRA
    "$BIN" render --run "$run" --split test --every "$EVERY"
    "$BIN" eval --run "$run" --split test --every "$EVERY"
  fi
  runs+=("$run")
done
"$BIN" eval --table "${runs[@]}"
