#!/bin/bash
# ff_compare.sh - forward-facing test beds for the fast mode (issue 34), and the
# fast mode's LLFF settings compared on them at a fixed number of steps (PSNR after N
# steps does not depend on the machine's load; steps/s is printed beside it).
#   bash bench/ff_compare.sh [WORK_DIR] [STEPS]      (defaults: /tmp/ff_bench, 200)
# Test beds (made once in WORK_DIR):
#   foxllff: the fox's 15 most frontal photos (camera directions within 27 degrees of
#            the mean of the shipped transforms.json's), `clnerf prepare`d, then made an
#            LLFF capture (poses_bounds.npy as LLFF's imgs2poses) by tools/colmap2llff.py;
#            factor 8 (135x240), llffhold 8: 13 train, 2 test
#   synthff: `clnerf synth --format llff --scene unbounded --size 504 --views 20`
#            (504x378, the objects inside a textured background sphere), factor 1:
#            17 train, 3 test
# Settings: ARGS_A / ARGS_B (extra train options, default: the config as it is, and
# --no_ndc False: NDC rays). Results: WORK_DIR/results.txt, one line a run.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
BIN=${CLNERF_BIN:-$ROOT/clnerf}
W=${1:-/tmp/ff_bench}
N=${2:-200}
CFG=${CFG:-$ROOT/configs/llff_ngp.txt}
FOX=$ROOT/../shared/data/fox
mkdir -p "$W"
cd "$W"
if [ ! -f foxllff/poses_bounds.npy ]; then
    [ -f "$FOX/transforms.json" ] || { echo "ff_compare: $FOX/transforms.json not found" >&2; exit 2; }
    rm -rf foxsel && mkdir foxsel
    python3 - "$FOX" <<'EOF' | while read -r f; do cp "$FOX/$f" foxsel/; done
import json, math, sys
t = json.load(open(sys.argv[1] + "/transforms.json"))
d = []
for f in t["frames"]:
    m = f["transform_matrix"]
    d.append((f["file_path"], [-m[i][2] for i in range(3)]))
mean = [sum(v[1][k] for v in d) for k in range(3)]
n = math.sqrt(sum(x * x for x in mean))
mean = [x / n for x in mean]
d.sort(key=lambda v: -sum(a * b for a, b in zip(v[1], mean)))
for p, _ in d[:15]:
    print(p)
EOF
    [ -d foxprep ] || "$BIN" prepare --images foxsel --out foxprep
    python3 "$ROOT/tools/colmap2llff.py" foxprep --out foxllff
fi
[ -f synthff/poses_bounds.npy ] || "$BIN" synth --out synthff --format llff --scene unbounded --size 504 --views 20
run() { # NAME DATA extra...
    local name=$1 data=$2
    shift 2
    rm -rf "$name"
    /usr/bin/time -f "%e s wall, %U s user, %S s sys" "$BIN" train --config "$CFG" --data "$data" --out "$name" \
        --iters "$N" --test-views 3 "$@" >"$name.log" 2>&1
    echo "$name: $(grep -E 'trained steps|test PSNR|wall' "$name.log" | tr '\n' ' ') load $(cut -d' ' -f1-3 /proc/loadavg)" |
        tee -a results.txt
}
read -r -a A <<<"${ARGS_A:-}"
read -r -a B <<<"${ARGS_B:---no_ndc False}"
run fox_a foxllff "${A[@]}"
run fox_b foxllff "${B[@]}"
run synth_a synthff --factor 1 "${A[@]}"
run synth_b synthff --factor 1 "${B[@]}"
