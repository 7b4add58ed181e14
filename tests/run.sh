#!/usr/bin/env bash
# tests/run.sh - runs every test binary on the default OpenCL device (PoCL here),
# then the kernel tests (those that open a device, unless marked TH_NO_OCLGRIND)
# under Oclgrind, which must report nothing. Prints "N passed, N failed" at the end.
set -u
BUILD=${BUILD:-build}
cd "$(dirname "$0")/.."
export CLNERF_BIN=${CLNERF_BIN:-$PWD/clnerf}
if [ "${SANITIZE:-0}" = 1 ]; then
  # intercept_tls_get_addr=0: with this gcc/glibc, LSan's record of a thread's dynamic
  # TLS blocks (those of dlopen'd libraries: PoCL's kernel objects, LLVM) can hold a
  # bogus range ("DTLS 37 at 0x2913-0x800003a15" with LSAN_OPTIONS=verbosity=1), and
  # its tracer then segfaults scanning it at exit, every time, in e.g. `clnerf train
  # --model ngp --iters 0` on the KLEVR synth scene. Off, LSan still scans static TLS,
  # stacks, globals and the heap.
  export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0:verify_asan_link_order=0:intercept_tls_get_addr=0}
  export LSAN_OPTIONS=suppressions=$PWD/tests/lsan.supp:print_suppressions=0
  export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
fi
passed=0; failed=0; skipped=0; failures=()
only=${TESTS:-}

run_one() { # name, log, command...
  local name=$1 log=$2; shift 2
  local t0=$SECONDS
  "$@" >"$log" 2>&1
  local rc=$?
  # LeakSanitizer's stop-the-world tracer itself sometimes segfaults at process exit
  # ("Tracer caught signal 11", google/sanitizers#1353) for reasons other than the one
  # above: a crash of the checker, not a leak report. Such a run proves nothing either
  # way, so it is run once more.
  if [ $rc -ne 0 ] && grep -q 'LeakSanitizer has encountered a fatal error' "$log" \
     && ! grep -q 'ERROR: LeakSanitizer: detected memory leaks' "$log"; then
    echo "note $name: LeakSanitizer's tracer crashed at exit (not a leak report); running it again"
    mv "$log" "$log.lsan-tracer-crash"
    "$@" >"$log" 2>&1
    rc=$?
  fi
  local p f s
  p=$(grep -oE '\[  PASSED  \] [0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  f=$(grep -oE '\[  FAILED  \] [0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  s=$(grep -oE '\[  SKIPPED \] [0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  p=${p:-0}; f=${f:-0}; s=${s:-0}
  if [ $rc -ne 0 ] && [ "$f" = 0 ]; then f=1; fi
  passed=$((passed + p)); failed=$((failed + f)); skipped=$((skipped + s))
  if [ "$f" != 0 ]; then
    failures+=("$name"); echo "FAIL $name (rc $rc, $((SECONDS - t0)) s)"
    # the failed assertions first, with the lines printed just before each (the tail
    # below may have scrolled past them), then the end of the log
    if grep -qE '^\[ +(LINE|ERROR) +\]' "$log"; then
      echo "    failed assertions:"; grep -B4 -E '^\[ +(LINE|ERROR) +\]' "$log" | head -40 | sed 's/^/    | /'
    fi
    sed 's/^/    /' "$log" | tail -60
  else
    echo "ok   $name: $p passed, $s skipped ($((SECONDS - t0)) s)"
  fi
}

mkdir -p "$BUILD/test-logs"
for t in tests/test_*.c; do
  name=$(basename "$t" .c)
  [ -n "$only" ] && ! echo " $only " | grep -q " $name " && continue
  run_one "$name" "$BUILD/test-logs/$name.log" "$BUILD/tests/$name"
done

# Oclgrind: a second OpenCL implementation that checks every access.
if [ "${NO_OCLGRIND:-0}" != 1 ] && command -v oclgrind >/dev/null; then
  for t in tests/test_*.c; do
    name=$(basename "$t" .c)
    [ -n "$only" ] && ! echo " $only " | grep -q " $name " && continue
    grep -q 'th_cl()' "$t" || continue
    grep -q 'TH_NO_OCLGRIND' "$t" && continue
    log="$BUILD/test-logs/$name.oclgrind.log"
    run_one "$name (oclgrind)" "$log" oclgrind --check-api --data-races --uninitialized "$BUILD/tests/$name"
    if grep -qE 'Invalid (read|write)|Uninitiali[sz]ed|data race|runtime error detected|Oclgrind - ' "$log"; then
      echo "FAIL $name (oclgrind reported errors)"; grep -E -A4 'Invalid|Uninitiali|race|error' "$log" | head -40
      failures+=("$name (oclgrind reports)"); failed=$((failed + 1))
    fi
  done
fi

echo
[ ${#failures[@]} -gt 0 ] && echo "failed: ${failures[*]}"
echo "tests: $passed passed, $failed failed, $skipped skipped"
[ "$failed" = 0 ]
