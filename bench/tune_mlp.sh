#!/usr/bin/env bash
# bench/tune_mlp.sh - sweeps the tile sizes of kernels/mlp.cl (the -D tunables, passed
# through $CLNERF_MLP_OPTS) and prints the "mlp vanilla network" figure of each
# configuration: GFLOP/s over every layer shape and product of the vanilla model,
# and its ratio to OpenBLAS on the same products, measured in the same run.
#
#   bash bench/tune_mlp.sh                 # the default sweep on the default device
#   DEVICE=gpu N=65536 REPS=5 bash bench/tune_mlp.sh
#   CONFIGS="-DMLP_TR=6 -DMLP_NV=4;-DMLP_TR=8 -DMLP_NV=3" bash bench/tune_mlp.sh
#
# Each configuration runs `clnerf bench --only mlp` (the OpenBLAS limits included),
# after a warm-up, median of REPS runs; the first run of a configuration also builds
# its kernels. Results are noisy when other processes use the CPU: check `uptime`.
# A configuration the host rejects (divisibility, register budget) prints its error.
set -u
cd "$(dirname "$0")/.."
BIN=${BIN:-./clnerf}
DEVICE=${DEVICE:-auto}
N=${N:-65536}
REPS=${REPS:-3}

if [ -z "${CONFIGS:-}" ]; then
  # register tiles (TR rows x NV vectors; AVX-512 has 32 registers), then the
  # work-group rows, the staged blocks and the weight-gradient chunk
  CONFIGS="-DMLP_TR=6 -DMLP_NV=4;-DMLP_TR=4 -DMLP_NV=4;-DMLP_TR=8 -DMLP_NV=3;-DMLP_TR=8 -DMLP_NV=2"
  CONFIGS="$CONFIGS;-DMLP_TR=12 -DMLP_NV=2;-DMLP_TR=7 -DMLP_NV=4;-DMLP_TR=5 -DMLP_NV=5"
  CONFIGS="$CONFIGS;-DMLP_LR=8;-DMLP_LR=32;-DMLP_NB=32;-DMLP_NB=128"
  CONFIGS="$CONFIGS;-DMLP_CHUNK=2048;-DMLP_CHUNK=8192"
fi

printf '%-44s %10s %10s %7s\n' "CLNERF_MLP_OPTS" "GFLOP/s" "OpenBLAS" "ratio"
IFS=';' read -ra cfgs <<< "$CONFIGS"
for cfg in "${cfgs[@]}"; do
  out=$(CLNERF_MLP_OPTS="$cfg" "$BIN" bench --device "$DEVICE" --only mlp --samples "$N" --reps "$REPS" 2>&1)
  line=$(printf '%s\n' "$out" | grep '^mlp vanilla network ')
  if [ -z "$line" ]; then
    printf '%-44s %s\n' "$cfg" "$(printf '%s\n' "$out" | grep -m1 'error' || echo 'failed')"
    continue
  fi
  # the table's columns: name (34 characters), value, unit, limit, ratio, ...
  printf '%s\n' "$line" | cut -c35- | awk -v c="$cfg" '{printf "%-44s %10s %10s %7s\n", c, $1, $3, $4}'
done
