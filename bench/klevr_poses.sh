#!/usr/bin/env bash
# bench/klevr_poses.sh - the seed report's task timed end to end on this machine: the
# 200 test poses of the real KLEVR metadata.json (../shared/data/klevr, 256x256, no
# images) rendered from a fast-mode run, as one command, `clnerf render --data DIR`
# with DIR holding only metadata.json. The run is trained on clnerf's synth scene
# rendered at the real poses (KLEVR images are not available), so the renders can also
# be scored against the synth's own test images.
#   CLNERF_BIN (default ./clnerf)  the binary
#   SECONDS_TRAIN (default 180)    fast-mode training time
#   SIZE (default 256)             synth image size (the metadata's own is 256)
#   OUT (default runs/klevr_poses)
#   REUSE_RUN=1                    render OUT/run again if it is there (no training: for
#                                  timing the render alone on one model)
# Prints the render's wall and CPU seconds (user + sys, its device threads included) and
# the load average around it: on a shared machine the CPU seconds are the steadier figure.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${CLNERF_BIN:-./clnerf}
META=${META:-../shared/data/klevr/metadata.json}
OUT=${OUT:-runs/klevr_poses}
SECONDS_TRAIN=${SECONDS_TRAIN:-180}
SIZE=${SIZE:-256}
[ -f "$META" ] || { echo "bench/klevr_poses.sh: $META not found" >&2; exit 2; }
mkdir -p "$OUT"
if [ ! -f "$OUT/synth/metadata.json" ]; then
  "$BIN" synth --out "$OUT/synth" --cameras "$META" --size "$SIZE" --supersample 2
fi
rm -rf "$OUT/poses" "$OUT/render"
if [ "${REUSE_RUN:-0}" = 1 ] && [ -f "$OUT/run/checkpoint.json" ]; then
  echo "klevr_poses: reusing the run in $OUT/run (REUSE_RUN=1)"
else
  rm -rf "$OUT/run"
  "$BIN" train --config configs/demo.txt --data "$OUT/synth" --out "$OUT/run" --time-limit "$SECONDS_TRAIN" \
    --N_iters 1000000 --i_weights 1000000
fi
mkdir -p "$OUT/poses"
cp "$META" "$OUT/poses/metadata.json"   # the poses alone
load0=$(cut -d' ' -f1-3 /proc/loadavg)
# wall and CPU of the render command alone (bash's times, run in this shell, not a
# subshell: its second line is the children's user and sys)
t0=$(date +%s.%N)
times > "$OUT/.times0"
"$BIN" render --run "$OUT/run" --data "$OUT/poses" --split test --out "$OUT/render"
times > "$OUT/.times1"
t1=$(date +%s.%N)
c0=$(tail -1 "$OUT/.times0")
c1=$(tail -1 "$OUT/.times1")
rm -f "$OUT/.times0" "$OUT/.times1"
load1=$(cut -d' ' -f1-3 /proc/loadavg)
secs() { echo "$1" | awk '{ s = 0; for (i = 1; i <= 2; i++) { split($i, a, "m"); sub("s", "", a[2]); s += a[1] * 60 + a[2] } printf "%.2f", s }'; }
cpu=$(echo "$(secs "$c1") - $(secs "$c0")" | bc)
n=$(ls "$OUT/render" | grep -cE '^rgba_[0-9]+\.png$')
echo "klevr_poses: $n test views at ${SIZE}x${SIZE} rendered from the poses alone in $(echo "$t1 - $t0" | bc) s wall" \
  "(with start-up), $cpu s CPU (user + sys); load average $load0 before, $load1 after (2 cores here: $(nproc))"
# the synth scene has images at those poses: score the renders against them
"$BIN" eval --pred "$OUT/render" --gt "$OUT/synth" --split test --quiet --json "$OUT/eval.json" | tail -4
