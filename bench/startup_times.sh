#!/usr/bin/env bash
# Start-up of clnerf commands, binaries one after the other (pairs against noise):
#   bash bench/startup_times.sh [BIN ...]     (default: ./clnerf)
# Times --version, devices, a bad-config error, info on lego_400 (reads image headers)
# and a one-view render of RUN (RUN=runs/lego30_s12 by default; skipped when absent).
set -u
cd "$(dirname "$0")/.."
REPS=${REPS:-3}
DATA=${DATA:-../shared/data/nerf_synthetic/lego_400}
RUN=${RUN:-runs/lego30_s12}
[ $# -gt 0 ] || set -- ./clnerf
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
t() { /usr/bin/time -f "%e" "$@" >/dev/null 2>"$tmp/err"; tail -1 "$tmp/err"; }
for i in $(seq "$REPS"); do
  for b in "$@"; do
    line="$b: version $(t "$b" --version) s, devices $(t "$b" devices) s"
    line="$line, bad-config $(t "$b" train --config "$tmp/none.txt") s"
    [ -d "$DATA" ] && line="$line, info $(t "$b" info --data "$DATA") s"
    if [ -d "$RUN" ]; then
      rm -rf "$tmp/r"
      line="$line, render-1 $(t "$b" render --run "$RUN" --split test --every 16 --max-views 1 --out "$tmp/r") s"
    fi
    echo "$line"
  done
done
