# tests/fuzz/fuzz.mk - libFuzzer targets for every parser (included by the Makefile).
#   make fuzz [FUZZ_SECONDS=600] [FUZZ_TARGETS="fuzz_config ..."]
#        builds build-fuzz/fuzz_* (clang, -fsanitize=fuzzer,address,undefined) and
#        runs each target for FUZZ_SECONDS, one process at a time at nice 10, on the
#        committed corpus and regressions; new inputs go to build-fuzz/corpus/<target>/,
#        crashes to build-fuzz/artifacts/<target>/ (copy them to
#        tests/fuzz/regressions/<target>/ once fixed).
#   make fuzz-replay   every committed corpus and regression input, once, through the
#        libFuzzer builds (the normal test suite does the same without libFuzzer:
#        tests/test_fuzz_replay.c)
#   make fuzz-merge    adds build-fuzz/corpus/<target>/ inputs that reach new
#        coverage to the committed tests/fuzz/corpus/<target>/
#   make fuzz-clean    removes build-fuzz/ (binaries, working corpus, logs)
# tests/fuzz/make_seeds.sh wrote the seed_* inputs; tests/fuzz/known_slow/ holds
# inputs that are handled but too slow to replay (see its README).
# The library code is compiled again with instrumentation into build-fuzz/ and
# archived, so a target links only the parsers it reaches (no OpenCL).

FUZZ_CC  ?= clang
FUZZ_CXX ?= clang++
FUZZ_SECONDS ?= 60
FUZZ_NICE ?= nice -n 10
FUZZ_DIR := build-fuzz
FUZZ_SAN := -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
FUZZ_CFLAGS := -std=c11 -O1 -g -Wall -Wextra -D_DEFAULT_SOURCE $(FUZZ_SAN) -fsanitize=fuzzer-no-link -MMD -MP
FUZZ_CXXFLAGS := -std=c++17 -O1 -g -Wall -Wextra $(FUZZ_SAN) -fsanitize=fuzzer-no-link -MMD -MP
FUZZ_LDLIBS := -ljansson -lOpenImageIO -lOpenImageIO_Util -lm -lpthread
# libFuzzer options: the committed inputs are small; images may be a few KiB
FUZZ_OPTS ?= -timeout=20 -rss_limit_mb=3072 -max_len=8192 -print_final_stats=1

# Leaks inside OpenImageIO/libpng (a longjmp over a C++ string in OIIO's PNG reader)
# are suppressed as in the test suite; the suppressions need full malloc stacks,
# which slow malloc tenfold, so only fuzz_image (the target that reaches OIIO's
# error paths) gets them.
FUZZ_ENV = LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0 \
           $$(case $$t in fuzz_image) echo ASAN_OPTIONS=fast_unwind_on_malloc=0;; esac)

FUZZ_ALL := $(patsubst tests/fuzz/%.c,%,$(sort $(wildcard tests/fuzz/fuzz_*.c)))
FUZZ_TARGETS ?= $(FUZZ_ALL)
FUZZ_LIBSRC := $(filter-out src/img/image_load.c,$(filter src/util/% src/cli/% src/scene/% src/img/% src/train/% src/view/query.c src/splat/ply.c src/splat/splat.c,$(SRC_C) $(SRC_CXX)))
FUZZ_LIBOBJ := $(patsubst %,$(FUZZ_DIR)/%.o,$(basename $(FUZZ_LIBSRC)))
FUZZ_LIB := $(FUZZ_DIR)/libclnerf-fuzz.a

.PHONY: fuzz fuzz-build fuzz-replay fuzz-merge fuzz-clean

$(FUZZ_DIR)/src/%.o: src/%.c
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) -c -o $@ $<

$(FUZZ_DIR)/src/%.o: src/%.cpp
	@mkdir -p $(dir $@)
	$(FUZZ_CXX) $(FUZZ_CXXFLAGS) -c -o $@ $<

$(FUZZ_LIB): $(FUZZ_LIBOBJ)
	rm -f $@
	ar rcs $@ $^

$(FUZZ_DIR)/fuzz_%: tests/fuzz/fuzz_%.c $(FUZZ_LIB)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) -MT $@ -MF $@.d -Isrc -Itests/fuzz -c -o $@.o $<
	$(FUZZ_CXX) $(FUZZ_SAN) -fsanitize=fuzzer -o $@ $@.o $(FUZZ_LIB) $(FUZZ_LDLIBS)

fuzz-build: $(FUZZ_ALL:%=$(FUZZ_DIR)/%)

# Each target: its committed corpus, its regressions, and what earlier runs found.
fuzz: fuzz-build
	@failed=""; for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_DIR)/corpus/$$t $(FUZZ_DIR)/artifacts/$$t tests/fuzz/corpus/$$t tests/fuzz/regressions/$$t; \
	  echo "fuzz: $$t for $(FUZZ_SECONDS) s (log: $(FUZZ_DIR)/$$t.log)"; \
	  dict=""; [ -f tests/fuzz/$$t.dict ] && dict="-dict=tests/fuzz/$$t.dict"; \
	  env $(FUZZ_ENV) $(FUZZ_NICE) $(FUZZ_DIR)/$$t $(FUZZ_OPTS) $$dict -max_total_time=$(FUZZ_SECONDS) \
	    -artifact_prefix=$(FUZZ_DIR)/artifacts/$$t/ \
	    $(FUZZ_DIR)/corpus/$$t tests/fuzz/corpus/$$t tests/fuzz/regressions/$$t >$(FUZZ_DIR)/$$t.log 2>&1 \
	    || failed="$$failed $$t"; \
	  grep -E '^#[0-9]+ +(INITED|DONE)|^(==[0-9]+==)?ERROR|^SUMMARY|^stat::(number_of_executed_units|peak_rss)' $(FUZZ_DIR)/$$t.log || true; \
	done; \
	if [ -n "$$failed" ]; then echo "fuzz: crashes in:$$failed (inputs in $(FUZZ_DIR)/artifacts/)"; exit 1; fi

fuzz-replay: fuzz-build
	@failed=""; for t in $(FUZZ_ALL); do \
	  env $(FUZZ_ENV) $(FUZZ_DIR)/$$t $(FUZZ_OPTS) -runs=0 tests/fuzz/corpus/$$t tests/fuzz/regressions/$$t \
	    >$(FUZZ_DIR)/$$t.replay.log 2>&1 || failed="$$failed $$t"; \
	  echo "fuzz-replay: $$t: $$(grep -E '^Done [0-9]+ runs' $(FUZZ_DIR)/$$t.replay.log | tail -1)"; \
	done; \
	if [ -n "$$failed" ]; then echo "fuzz-replay: failures in:$$failed (logs: $(FUZZ_DIR)/<target>.replay.log)"; exit 1; fi

fuzz-merge: fuzz-build
	@set -e; for t in $(FUZZ_TARGETS); do \
	  mkdir -p $(FUZZ_DIR)/corpus/$$t tests/fuzz/corpus/$$t; \
	  $(FUZZ_DIR)/$$t $(FUZZ_OPTS) -merge=1 tests/fuzz/corpus/$$t $(FUZZ_DIR)/corpus/$$t 2>&1 | grep -E 'MERGE-OUTER: [0-9]+ new files' || true; \
	done

fuzz-clean:
	rm -rf $(FUZZ_DIR)

-include $(shell find $(FUZZ_DIR) -name '*.d' 2>/dev/null)
