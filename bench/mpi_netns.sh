#!/usr/bin/env bash
# bench/mpi_netns.sh - clnerf's MPI scale-out across two "hosts" simulated as network
# namespaces on this machine: namespaces clnerf<PID>a and clnerf<PID>b joined by a veth
# pair (10.77.0.1/24 and 10.77.0.2/24; nothing else is reachable from them), mpirun
# started in namespace a (the head node: rank 0 there), rank 1's daemon (orted) started
# in namespace b through a launcher script in the place of ssh, Open MPI's TCP transport
# (--mca pml ob1 --mca btl tcp,self) held to the veth's subnet. So every byte between the
# ranks (gradients, their sum, the daemon's messages) crosses the veth, whose counters
# are printed. The namespaces and the veth are removed on every exit (trap).
#
#   bash bench/mpi_netns.sh                      # the benchmark: vanilla, 1 x 1 core vs 2 x 1 core (one per namespace)
#   ITERS=40 bash bench/mpi_netns.sh
#   bash bench/mpi_netns.sh run train --out DIR --iters 50 ...   # one 2-rank job, clnerf ARGS
#
# Needs root (ip netns, ip link) and Open MPI's mpirun. Exit 77 when they are missing
# (with a one-line message), else mpirun's (clnerf's) exit code. Env: BIN (./clnerf),
# NET (10.77.0: the /24 used inside the namespaces), ITERS (40), RUNS (1: pairs of runs),
# OUT (runs/mpi_netns), PLAIN (1: also the 2 x 1 run without namespaces, for comparison),
# CORES ("0 1": the core of rank 0 and of rank 1, taskset; "" for no pinning).
set -uo pipefail
cd "$(dirname "$0")/.." || exit 2
BIN=${BIN:-${CLNERF_BIN:-./clnerf}}
case $BIN in /*) ;; *) BIN=$PWD/$BIN ;; esac
NET=${NET:-10.77.0}
CORES=${CORES-0 1}
ITERS=${ITERS:-40}
RUNS=${RUNS:-1}
OUT=${OUT:-runs/mpi_netns}

skip() { echo "mpi_netns: skipped: $*" >&2; exit 77; }
[ "$(id -u)" = 0 ] || skip "needs root (ip netns add, ip link add); run as root or in CI"
command -v ip >/dev/null 2>&1 || skip "the ip command is missing (apt-get install iproute2)"
command -v mpirun >/dev/null 2>&1 || skip "mpirun is missing (apt-get install openmpi-bin libopenmpi-dev)"
[ -x "$BIN" ] || { echo "mpi_netns: error: $BIN: no clnerf binary (make first)" >&2; exit 2; }

P=$$
NSA=clnerf${P}a NSB=clnerf${P}b VA=cnv${P}a VB=cnv${P}b
TMP=$(mktemp -d /tmp/clnerf-netns.XXXXXX)
cleanup() {
  # processes left in the namespaces (a daemon after a failed job) are ours: end them
  for ns in "$NSA" "$NSB"; do
    for pid in $(ip netns pids "$ns" 2>/dev/null); do kill -9 "$pid" 2>/dev/null; done
  done
  ip netns del "$NSA" 2>/dev/null
  ip netns del "$NSB" 2>/dev/null
  ip link del "$VA" 2>/dev/null
  rm -rf "$TMP"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM HUP

ip netns add "$NSA" 2>"$TMP/err" || skip "ip netns add failed: $(head -1 "$TMP/err") (no CAP_SYS_ADMIN in this container?)"
ip netns add "$NSB" 2>"$TMP/err" || skip "ip netns add failed: $(head -1 "$TMP/err")"
if ! { ip link add "$VA" type veth peer name "$VB" && ip link set "$VA" netns "$NSA" && ip link set "$VB" netns "$NSB" &&
       ip -n "$NSA" addr add "$NET.1/24" dev "$VA" && ip -n "$NSB" addr add "$NET.2/24" dev "$VB" &&
       ip -n "$NSA" link set "$VA" up && ip -n "$NSB" link set "$VB" up &&
       ip -n "$NSA" link set lo up && ip -n "$NSB" link set lo up; } 2>"$TMP/err"; then
  skip "cannot make the veth pair: $(head -1 "$TMP/err")"
fi

# the launcher in the place of ssh: "agent HOST COMMAND..." runs COMMAND in namespace HOST
cat >"$TMP/agent" <<'EOF'
#!/bin/sh
h=$1; shift
exec ip netns exec "$h" /bin/sh -c "$*"
EOF
chmod +x "$TMP/agent"

# received and sent bytes of namespace a's veth end: everything rank 0 exchanged
veth_bytes() { ip -n "$NSA" -s -j link show "$VA" 2>/dev/null | grep -oE '"(rx|tx)":\{"bytes":[0-9]+' | grep -oE '[0-9]+$' | tr '\n' ' '; }

pin() { # the core of rank $1 ("" when CORES is empty)
  local c; c=$(echo "$CORES" | cut -d' ' -f$(($1 + 1)))
  [ -n "$CORES" ] && [ -n "$c" ] && echo "taskset -c $c"
}

# shellcheck disable=SC2054 # commas inside MCA values
MPIRUN=(mpirun --allow-run-as-root --oversubscribe --bind-to none --mca plm_rsh_agent "$TMP/agent"
        --mca pml ob1 --mca btl tcp,self --mca btl_tcp_if_include "$NET.0/24" --mca oob_tcp_if_include "$NET.0/24")

# run2 ARGS...: a 2-rank job, rank 0 in namespace a, rank 1 in namespace b; prints the veth's bytes
run2() {
  local b0 b1
  read -r -a b0 <<<"$(veth_bytes)"
  echo "netns: rank 0 in $NSA ($NET.1, with mpirun), rank 1 in $NSB ($NET.2), veth $VA-$VB, btl tcp"
  # shellcheck disable=SC2046 # $(pin R): "taskset -c C" as words, or nothing
  ip netns exec "$NSA" "${MPIRUN[@]}" -n 1 -H localhost $(pin 0) "$BIN" "$@" : -n 1 -H "$NSB" $(pin 1) "$BIN" "$@"
  local rc=$?
  read -r -a b1 <<<"$(veth_bytes)"
  local rx=$(( ${b1[0]:-0} - ${b0[0]:-0} )) tx=$(( ${b1[1]:-0} - ${b0[1]:-0} ))
  echo "veth bytes ($NSA side): received $rx, sent $tx, total $((rx + tx))"
  return $rc
}

# run1 ARGS...: the same as one rank of one core (in namespace a)
run1() {
  # shellcheck disable=SC2046
  ip netns exec "$NSA" "${MPIRUN[@]}" -n 1 -H localhost $(pin 0) "$BIN" "$@"
}

if [ "${1:-}" = run ]; then
  shift
  run2 "$@"
  exit $?
fi

VANILLA=(train --iters "$ITERS" --N_rand 512 --N_samples 32 --N_importance 32 --netchunk 16384 --netwidth 128
         --netwidth_fine 128 --i_print 1000000)
mkdir -p "$OUT"
export POCL_MAX_PTHREAD_COUNT=1 CLNERF_MPI_TIMES=1
for r in $(seq 1 "$RUNS"); do
  echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
  run1 "${VANILLA[@]}" --out "$OUT/one" 2>&1 | tr '\r' '\n' | tee "$TMP/one.log" | grep -E 'trained steps|per step'
  echo "load after 1 x 1: $(cut -d' ' -f1-3 /proc/loadavg)"
  run2 "${VANILLA[@]}" --out "$OUT/two" 2>&1 | tr '\r' '\n' | tee "$TMP/two.log" | grep -E 'trained steps|per step|netns|veth bytes'
  echo "load after 2 x 1: $(cut -d' ' -f1-3 /proc/loadavg)"
  if [ "${PLAIN:-0}" = 1 ]; then # the same 2 x 1 without namespaces (shared memory), for comparison
    mpirun --allow-run-as-root --oversubscribe --bind-to core -n 2 "$BIN" "${VANILLA[@]}" --out "$OUT/plain" 2>&1 |
      tr '\r' '\n' | grep -E 'trained steps|per step' | sed 's/^/plain 2 x 1: /'
    echo "load after plain 2 x 1: $(cut -d' ' -f1-3 /proc/loadavg)"
  fi
  t1=$(grep -oE 'in [0-9.]+ s \([0-9.]+ it/s' "$TMP/one.log" | grep -oE '[0-9.]+ it/s' | grep -oE '^[0-9.]+')
  t2=$(grep -oE 'in [0-9.]+ s \([0-9.]+ it/s' "$TMP/two.log" | grep -oE '[0-9.]+ it/s' | grep -oE '^[0-9.]+')
  tot=$(grep -oE 'total [0-9]+' "$TMP/two.log" | grep -oE '[0-9]+$')
  if [ -z "$t1" ] || [ -z "$t2" ]; then
    echo "mpi_netns: error: a run failed (logs above)" >&2
    exit 1
  fi
  awk -v a="$t1" -v b="$t2" -v n="$ITERS" -v t="${tot:-0}" -v r="$r" 'BEGIN {
    printf "run %d: 1 x 1: %.2f it/s (%.3f s/step); 2 x 1 across the namespaces: %.2f it/s (%.3f s/step): %.2fx; veth %.2f MB per step\n",
           r, a, 1 / a, b, 1 / b, b / a, t / n / 1e6 }'
done
