#!/usr/bin/env bash
# bench/ngp_steps.sh - the fast mode's learning per step (issue #15): trains
# configs/lego_400_ngp.txt on the shared 400x400 lego scene and scores every 8th test
# view (25 views) after 1k, 2k, 5k, 10k, 20k and 35k steps (nerfacc's instant-ngp
# rerun: 35.87 dB after 35k steps of 2^18 samples; docs/nerf-reference.md section 5).
# Per-step figures do not depend on the machine's speed or load, only on the settings.
#
#   bash bench/ngp_steps.sh                        # to 35k steps (hours on 2 cores)
#   ITERS=5000 bash bench/ngp_steps.sh             # stop at 5k (the points up to it)
#   RUN=runs/x EXTRA="--random_bkgd False" bash bench/ngp_steps.sh
#   bash bench/ngp_steps.sh --resume                # continue RUN after a stop
#
# Writes RUN/test.csv (seconds,step,test_psnr,views) and RUN/test_curve.png.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
RUN=${RUN:-runs/lego_400_ngp_steps}
DATA=${DATA:-../shared/data/nerf_synthetic/lego_400}
ITERS=${ITERS:-35000}
STEPS=${STEPS:-1000,2000,5000,10000,20000,35000}
EXTRA=${EXTRA:-}
RESUME=""
if [ "${1:-}" = "--resume" ]; then RESUME="--resume"; else rm -rf "$RUN"; fi
"$BIN" train --config configs/lego_400_ngp.txt --data "$DATA" --out "$RUN" --iters "$ITERS" \
    --test-steps "$STEPS" --test-views 25 --i_weights 1000 $RESUME $EXTRA
echo "== test PSNR after each step count ($RUN/test.csv)"
cat "$RUN/test.csv"
