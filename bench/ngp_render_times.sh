#!/usr/bin/env bash
# bench/ngp_render_times.sh - issue #15's render-time check: trains a scene in the fast mode
# in stages (each stage resumes the last) and after each one times the render of the
# same test views, so the slow case (early, before the occupancy grid has pruned the
# empty space) and the trained case are both measured.
#
#   bash bench/ngp_render_times.sh                                  # the fox capture at 270x480
#   CONFIG=configs/lego_400_ngp.txt DATA=../shared/data/nerf_synthetic/lego_400 bash bench/ngp_render_times.sh
#
# STAGES: cumulative seconds of training after which to render (default 0 30 90 300;
# 0 = the fresh model, one step); EVERY / MAX: which test views (every 8th, 2 of them).
# Prints one line per stage: seconds, step, seconds per view (the render alone: rays,
# network, compositing and the read-back; not the image writing) and their maximum.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
CONFIG=${CONFIG:-configs/capture_ngp.txt}
DATA=${DATA:-../shared/data/fox}
RUN=${RUN:-runs/render_times}
STAGES=${STAGES:-0 30 90 300}
EVERY=${EVERY:-8}
MAX=${MAX:-2}
EXTRA=${EXTRA:---downscale 4}  # 270x480: configs/capture_ngp.txt sets no resolution
rm -rf "$RUN"
done_s=0
echo "seconds,step,view_seconds,max_view_seconds"
for st in $STAGES; do
  if [ "$st" = 0 ]; then
    "$BIN" train --config "$CONFIG" --data "$DATA" --out "$RUN" --iters 1 $EXTRA >"$RUN.train.log" 2>&1
  else
    "$BIN" train --config "$CONFIG" --data "$DATA" --out "$RUN" --resume --time-limit $((st - done_s)) $EXTRA \
      >>"$RUN.train.log" 2>&1
    done_s=$st
  fi
  step=$(sed -n 's/.*"step": *\([0-9]*\).*/\1/p' "$RUN/checkpoint.json" | head -1)
  times=$("$BIN" render --run "$RUN" --split test --every "$EVERY" --max-views "$MAX" --out "$RUN/render_$st" 2>&1 |
          sed -n 's/.* in \([0-9.]*\) s, ETA.*/\1/p' | tr '\n' ' ')
  max=$(echo "$times" | tr ' ' '\n' | sort -g | tail -1)
  echo "$st,$step,${times% },$max"
done
