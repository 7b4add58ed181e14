#!/usr/bin/env bash
# tools/demo.sh CLNERF - the main job on the built-in scene: train, render the
# test views (RGB, depth, opacity, comparison sheets), evaluate, print the PSNR.
# Called by `make demo`; finishes within 10 minutes on 2 cores.
set -euo pipefail
BIN=${1:-./clnerf}
RUN=${DEMO_RUN:-runs/demo}
CONFIG=${DEMO_CONFIG:-configs/demo.txt}
TRAIN_SECONDS=${DEMO_SECONDS:-180}
rm -rf "$RUN"   # the demo's own run directory, remade each time
echo "== clnerf demo: train on the built-in synthetic scene for up to ${TRAIN_SECONDS} s"
# the test PSNR every 60 s of training (scoring time not counted) goes to $RUN/test.csv
"$BIN" train --config "$CONFIG" --out "$RUN" --time-limit "$TRAIN_SECONDS" --test-every 60 --test-views 20
echo "== render the test views"
"$BIN" render --run "$RUN" --split test --every 4
echo "== evaluate"
"$BIN" eval --run "$RUN" --split test --every 4 --json "$RUN/eval.json"
echo "== done: renders and comparison sheets in $RUN/render_test, training curve $RUN/curve.png,"
echo "   test PSNR against training time $RUN/test_curve.png"
