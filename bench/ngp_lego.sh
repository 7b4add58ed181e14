#!/usr/bin/env bash
# bench/ngp_lego.sh - the fast mode's quality-versus-time run (issue #7's measurement):
# trains configs/lego_400_ngp.txt on the shared 400x400 lego scene for a fixed wall
# time, scoring every 8th test view (25 views) every EVERY seconds of training (the
# scoring time is not counted), then renders and evaluates those views (PSNR, SSIM,
# LPIPS when weights are installed) and times one 400x400 render.
#
#   bash bench/ngp_lego.sh                     # 30 minutes, a point every 5 minutes
#   SECONDS_TOTAL=600 EVERY=120 bash bench/ngp_lego.sh
#
# Writes RUN/test.csv (seconds,step,test_psnr,views), RUN/test_curve.png (test PSNR
# against seconds of training), RUN/curve.png (train loss/PSNR), RUN/eval.json.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
RUN=${RUN:-runs/lego_400_ngp}
DATA=${DATA:-../shared/data/nerf_synthetic/lego_400}
SECONDS_TOTAL=${SECONDS_TOTAL:-1800}
EVERY=${EVERY:-300}
EXTRA=${EXTRA:-}
rm -rf "$RUN"
"$BIN" train --config configs/lego_400_ngp.txt --data "$DATA" --out "$RUN" --time-limit "$SECONDS_TOTAL" \
    --test-every "$EVERY" --test-views 25 $EXTRA
"$BIN" render --run "$RUN" --split test --every 8
"$BIN" eval --run "$RUN" --split test --every 8 --json "$RUN/eval.json"
echo "== test PSNR against seconds of training ($RUN/test.csv, $RUN/test_curve.png)"
cat "$RUN/test.csv"
