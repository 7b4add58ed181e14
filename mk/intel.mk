# mk/intel.mk - the suite on a second vendor's OpenCL: Intel's OpenCL CPU runtime, from
# PyPI into a local venv (nothing under /etc, nothing system-wide; ignored by git).
#   make intel-rt     install it (pinned; a quick no-op when those versions are present)
#   make test-intel   install, build, run tests/run_intel.sh: the kernel tests and the
#                     end-to-end training, render and eval tests with ONLY Intel's platform
#                     visible (OCL_ICD_VENDORS = a directory holding just its .icd)
# PoCL stays the default everywhere else. INTEL_VENV=DIR puts the venv elsewhere.

INTEL_VENV ?= .venv-intel
INTEL_PYTHON ?= python3
# Every package pinned, installed with --no-deps: the same files on every machine.
INTEL_PKGS := intel-opencl-rt==2026.2.0 intel-cmplr-lib-rt==2026.2.0 intel-cmplr-lic-rt==2026.2.1 \
              tbb==2023.2.0 tcmlib==1.6.0
INTEL_STAMP := $(INTEL_VENV)/clnerf-pins

.PHONY: intel-rt test-intel

# The stamp holds the pin list; it is written last, so an interrupted install is redone.
# clnerf-icd/intel.icd names the runtime by absolute path; clnerf-lib/ links the venv's
# libraries except its libOpenCL.so (the system's ICD loader must stay the one in use).
intel-rt:
	@if [ -f "$(INTEL_STAMP)" ] && [ "$$(cat "$(INTEL_STAMP)")" = "$(INTEL_PKGS)" ] && \
	    [ -f "$(INTEL_VENV)/lib/libintelocl.so" ]; then \
	  echo "make intel-rt: Intel's OpenCL runtime present in $(INTEL_VENV)"; \
	else \
	  echo "make intel-rt: installing $(INTEL_PKGS) into $(INTEL_VENV)"; \
	  rm -rf "$(INTEL_VENV)" && $(INTEL_PYTHON) -m venv "$(INTEL_VENV)" && \
	  "$(INTEL_VENV)/bin/pip" install -q --disable-pip-version-check --no-deps $(INTEL_PKGS) && \
	  [ -f "$(INTEL_VENV)/lib/libintelocl.so" ] || { echo "make intel-rt: the install failed (pip, or no libintelocl.so in $(INTEL_VENV)/lib)" >&2; exit 1; }; \
	  v=$$(cd "$(INTEL_VENV)" && pwd) && \
	  mkdir -p "$$v/clnerf-icd" "$$v/clnerf-lib" && echo "$$v/lib/libintelocl.so" >"$$v/clnerf-icd/intel.icd" && \
	  for f in "$$v"/lib/*.so* "$$v"/lib/*.rtl; do \
	    case "$${f##*/}" in libOpenCL*) ;; *) ln -sf "$$f" "$$v/clnerf-lib/";; esac; \
	  done && \
	  echo "$(INTEL_PKGS)" >"$(INTEL_STAMP)"; \
	fi

test-intel: deps intel-rt
	$(MAKE) tests
	BUILD=$(BUILD) CLNERF_BIN=$(abspath $(BIN)) INTEL_VENV=$(INTEL_VENV) bash tests/run_intel.sh
