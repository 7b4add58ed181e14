#!/usr/bin/env bash
# bench/klevr_table.sh - the seed report's experiment table on a KLEVR scene:
# trains configs/klevr_exp1..4.txt on the same scene, renders and scores every
# EVERY-th test view, and prints the markdown table (setting | PSNR | SSIM | LPIPS).
#
#   bash bench/klevr_table.sh                 # a KLEVR synth scene at the real poses
#   DATA=path/to/klevr_scene bash bench/klevr_table.sh
#   SECONDS_PER_RUN=3600 SIZE=128 bash bench/klevr_table.sh
#   RANKS=2 bash bench/klevr_table.sh         # the four side by side under one mpirun
#   RANKS=2 MPIRUN_ARGS="--hostfile hosts" bash bench/klevr_table.sh   # ... over a cluster
#
# Without DATA it renders clnerf's synth scene at the poses, intrinsics and split
# ids of ../shared/data/klevr/metadata.json (images are not shared), at SIZE px.
#
# RANKS=K: the four trainings run at once as the four MPMD contexts of one mpirun
# (`mpirun -n K clnerf train exp1 : -n K clnerf train exp2 : ...`, 4K ranks in all), each
# context a data-parallel job of its own (-x CLNERF_MPI_APPS=1 in each context: mpirun's -x
# is per context; src/mpi/par.h), so the four
# share a cluster; then each run is rendered and scored by all 4K ranks. Each training's
# output goes to OUT/expI.train.log. One failing training ends the mpirun job (Open MPI
# ends the job when a process exits non-zero); the runs that finished keep their
# checkpoints. MPIRUN (mpirun) and MPIRUN_ARGS (e.g. --hostfile FILE, --oversubscribe)
# are passed on; as root, --allow-run-as-root is added.
set -euo pipefail
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
OUT=${OUT:-runs/klevr_table}
SECONDS_PER_RUN=${SECONDS_PER_RUN:-600}
SIZE=${SIZE:-64}
EVERY=${EVERY:-8}
EXTRA=${EXTRA:-}
RANKS=${RANKS:-}
mkdir -p "$OUT"
if [ -z "${DATA:-}" ]; then
  DATA=$OUT/scene
  if [ ! -f "$DATA/metadata.json" ]; then
    "$BIN" synth --out "$DATA" --format klevr --cameras ../shared/data/klevr/metadata.json --size "$SIZE"
  fi
fi

runs=() todo=()
for i in 1 2 3 4; do
  runs+=("$OUT/exp$i")
  [ -f "$OUT/exp$i/eval.json" ] || todo+=("$i")
done

if [ -n "$RANKS" ]; then
  case $RANKS in *[!0-9]*|0) echo "klevr_table: error: RANKS=$RANKS: give a number of ranks per training (1 or more)" >&2; exit 2 ;; esac
  command -v "${MPIRUN:-mpirun}" >/dev/null || { echo "klevr_table: error: RANKS=$RANKS needs ${MPIRUN:-mpirun} (apt-get install openmpi-bin)" >&2; exit 2; }
  mpi=("${MPIRUN:-mpirun}")
  [ "$(id -u)" = 0 ] && mpi+=(--allow-run-as-root)
  # shellcheck disable=SC2206
  mpi+=(${MPIRUN_ARGS:-})
  if [ ${#todo[@]} -gt 0 ]; then
    ctx=()
    for i in "${todo[@]}"; do
      run=$OUT/exp$i
      rm -rf "$run" "$run.train.log"
      [ ${#ctx[@]} -gt 0 ] && ctx+=(:)
      # each context's output to its own log (bash execs clnerf: the rank is clnerf itself);
      # EXTRA split into words on purpose
      # shellcheck disable=SC2206
      ctx+=(-n "$RANKS" -x CLNERF_MPI_APPS=1 bash -c "exec \"\$0\" \"\$@\" >>'$run.train.log' 2>&1" "$BIN" train --config "configs/klevr_exp$i.txt"
            --data "$DATA" --out "$run" --time-limit "$SECONDS_PER_RUN" --i_weights 100000000 $EXTRA)
    done
    echo "training exp${todo[*]} side by side: ${#todo[@]} jobs of $RANKS rank(s) under one mpirun (logs: $OUT/expI.train.log)"
    rc=0
    CLNERF_MPI_APPS=1 "${mpi[@]}" "${ctx[@]}" || rc=$?
    for i in "${todo[@]}"; do
      echo "exp$i: $(tr '\r' '\n' <"$OUT/exp$i.train.log" | grep -E '^trained steps|error' | tail -1)"
    done
    [ "$rc" = 0 ] || { echo "klevr_table: error: the mpirun job of the trainings failed (exit $rc; see $OUT/exp*.train.log)" >&2; exit "$rc"; }
    all=$((RANKS * ${#todo[@]}))
    for i in "${todo[@]}"; do
      "${mpi[@]}" -n "$all" "$BIN" render --run "$OUT/exp$i" --split test --every "$EVERY"
      "${mpi[@]}" -n "$all" "$BIN" eval --run "$OUT/exp$i" --split test --every "$EVERY"
    done
  fi
else
  for i in "${todo[@]}"; do
    run=$OUT/exp$i
    rm -rf "$run"
    "$BIN" train --config configs/klevr_exp$i.txt --data "$DATA" --out "$run" \
        --time-limit "$SECONDS_PER_RUN" --i_weights 100000000 $EXTRA
    "$BIN" render --run "$run" --split test --every "$EVERY"
    "$BIN" eval --run "$run" --split test --every "$EVERY"
  done
fi
"$BIN" eval --table "${runs[@]}"
