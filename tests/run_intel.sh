#!/usr/bin/env bash
# tests/run_intel.sh - the test suite on a second vendor's OpenCL: Intel's CPU runtime
# (installed from PyPI into a venv by `make intel-rt`, mk/intel.mk), with ONLY that
# platform visible: OCL_ICD_VENDORS names a directory holding just its .icd file, so
# neither PoCL nor Oclgrind is seen, and `--device auto` (every test's default) opens it.
# Its libraries come first on LD_LIBRARY_PATH (a directory of links to the venv's lib/
# without its own libOpenCL.so, so the system ICD loader still dispatches): without
# them the system's older libtbb.so.12, already loaded with OpenImageIO, is the one the
# runtime binds to, and clGetPlatformIDs then finds no platform.
#
#   INTEL_VENV=DIR   the venv (default .venv-intel)
#   TESTS="a b"      run these tests (default: INTEL_TESTS below); TESTS=all: every test
#   BUILD, CLNERF_BIN as for tests/run.sh
# Prints tests/run.sh's "N passed, N failed" line; no Oclgrind pass (Oclgrind is another
# platform, hidden here).
set -u
cd "$(dirname "$0")/.."
venv=${INTEL_VENV:-.venv-intel}
case $venv in /*) ;; *) venv=$PWD/$venv ;; esac
if [ ! -f "$venv/clnerf-icd/intel.icd" ] || [ ! -d "$venv/clnerf-lib" ]; then
  echo "run_intel.sh: Intel's OpenCL runtime is not installed in $venv (run 'make intel-rt')" >&2
  exit 2
fi

# The kernel tests (every test that opens a device with th_cl(), as tests/run.sh's
# Oclgrind pass picks them: the fast mode's training and render, eval, LPIPS, LLFF and
# forward-facing scenes among them), and the end-to-end tests through the binary whose
# device work the kernel tests do not already cover: vanilla training, resume and its
# bits (test_train: the vanilla model's backward failed there before render_bwd's fix),
# the fast mode's train -> render -> eval CLI (test_ngp_cli), renders from poses
# (test_render_poses) and device failures / --device by platform name
# (test_device_failures). Measured at load 10-15 on 2 cores: 766 s for these 31 test files (161 tests).
# Left to the PoCL run: bad-input tables, CLI plumbing, MPI, viewer, prepare/COLMAP,
# crash safety, seed configs and the scene readers (their device work repeats the
# above, at 20+ minutes more).
INTEL_TESTS="$(grep -l 'th_cl()' tests/test_*.c | xargs -n1 basename | sed 's/\.c$//' | tr '\n' ' ')"
INTEL_TESTS="$INTEL_TESTS test_train test_ngp_cli test_render_poses test_device_failures"
tests=${TESTS:-$INTEL_TESTS}
[ "$tests" = all ] && tests=""

export OCL_ICD_VENDORS=$venv/clnerf-icd
export LD_LIBRARY_PATH=$venv/clnerf-lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
unset OCL_ICD_FILENAMES OPENCL_VENDOR_PATH
# the runtime must be the one that answers: a one-line check before the suite
dev=$("${CLNERF_BIN:-$PWD/clnerf}" devices 2>&1 | head -1)
echo "run_intel.sh: $dev"
case $dev in *"Intel(R) OpenCL"*) ;; *) echo "run_intel.sh: Intel's platform is not the one visible" >&2; exit 1 ;; esac
TESTS="$tests" NO_OCLGRIND=1 exec bash tests/run.sh
