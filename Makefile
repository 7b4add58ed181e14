# clnerf - build, dependencies, tests, demo, bench.
#   make            build ./clnerf
#   make deps       install the Debian packages below (no-op when present)
#   make test       install, build, run every test (PoCL, then kernel tests under Oclgrind)
#   make test SANITIZE=1   the same with AddressSanitizer + UndefinedBehaviorSanitizer
#   make demo       install, build, train + render + eval on the built-in scene
#   make bench      clnerf bench

# The one list of Debian packages the project needs (build, tests, benchmark reference;
# colmap and ffmpeg for `clnerf prepare`; libmicrohttpd for `clnerf view`, and chromium,
# its driver, python3-selenium and curl for the viewer's tests; Open MPI for `mpirun -n K clnerf ...`).
DEB_PACKAGES := build-essential pkg-config pocl-opencl-icd ocl-icd-opencl-dev opencl-headers \
                libopenimageio-dev libjansson-dev libopenblas-dev oclgrind libcmocka-dev clang \
                colmap ffmpeg libmicrohttpd-dev chromium chromium-driver python3-selenium curl \
                openmpi-bin libopenmpi-dev

CC  ?= cc
CXX ?= c++
SANITIZE ?= 0
# The Oclgrind pass runs with `make test`; the sanitizer run skips it unless NO_OCLGRIND=0.
NO_OCLGRIND ?= $(SANITIZE)
ifeq ($(SANITIZE),1)
BUILD := build-san
SANFLAGS := -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined
BIN := $(BUILD)/clnerf
else
BUILD := build
SANFLAGS :=
BIN := clnerf
endif

OPT ?= -O2
WARN := -Wall -Wextra
CFLAGS += -std=c11 $(OPT) -g $(WARN) -D_DEFAULT_SOURCE -MMD -MP $(SANFLAGS)
CXXFLAGS += -std=c++17 $(OPT) -g $(WARN) -MMD -MP $(SANFLAGS)
LDLIBS := -lOpenCL -ljansson -lmicrohttpd -lopenblas -lm -lpthread -ldl
# OpenImageIO is not linked into the binary: image.cpp is a shared module, embedded and
# loaded at the first image call (src/img/image_load.c), which takes these from the binary
LDFLAGS += $(SANFLAGS) -Wl,--dynamic-list=src/img/exports.list
IMG_LIBS := -lOpenImageIO -lOpenImageIO_Util

# MPI (src/mpi/par.c): in the default build, so that CI and every binary can run under
# mpirun; MPI starts only when a launcher started the process. `make MPI=0` builds without
# (par.c is then one rank) where Open MPI is not installed.
MPI ?= 1
ifeq ($(MPI),1)
CFLAGS += -DCLNERF_MPI $(shell pkg-config --cflags ompi-c 2>/dev/null)
LDLIBS += $(shell pkg-config --libs ompi-c 2>/dev/null || echo -lmpi)
endif

SRC_C   := $(shell find src -name '*.c' | sort)
SRC_CXX := $(shell find src -name '*.cpp' | sort)
KERNELS := kernels/common.clh $(sort $(wildcard kernels/*.cl))
WEB     := $(sort $(wildcard web/*.html web/*.js web/*.css))
OBJ     := $(SRC_C:%.c=$(BUILD)/%.o) $(BUILD)/kernels_embed.o $(BUILD)/web_embed.o $(BUILD)/img_embed.o
LIBOBJ  := $(filter-out $(BUILD)/src/main.o,$(OBJ))

TEST_SRC  := $(sort $(wildcard tests/test_*.c))
TEST_BINS := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
TEST_LIB  := $(patsubst %.c,$(BUILD)/%.o,tests/harness.c $(sort $(wildcard tests/ref/*.c)))

.PHONY: all deps test demo bench clean check-deps tests
.SECONDARY: $(TEST_LIB)
all: $(BIN)

# ---------------------------------------------------------------------------
# dependencies: apt-get (through sudo when not root); a quick no-op when present
deps:
	@missing=""; for p in $(DEB_PACKAGES); do \
	  dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "make deps: installing$$missing"; \
	  SUDO=""; [ "$$(id -u)" != 0 ] && SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq --no-install-recommends $$missing; \
	else echo "make deps: all packages present"; fi

# ---------------------------------------------------------------------------
# build
$(BIN): $(OBJ) src/img/exports.list
	$(CC) $(LDFLAGS) -o $@ $(OBJ) $(LDLIBS)

$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c -o $@ $<

# the C++ shim over OpenImageIO: a shared module (see src/img/image_load.c)
$(BUILD)/%.pic.o: %.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fPIC -c -o $@ $<

$(BUILD)/img_module.so: $(SRC_CXX:%.cpp=$(BUILD)/%.pic.o)
	$(CXX) -shared $(SANFLAGS) -o $@ $^ $(IMG_LIBS)

$(BUILD)/tools/embed: tools/embed.c
	@mkdir -p $(dir $@)
	$(CC) -O1 -o $@ $<

$(BUILD)/kernels_embed.c: $(BUILD)/tools/embed $(KERNELS)
	$(BUILD)/tools/embed $@ $(KERNELS)

$(BUILD)/kernels_embed.o: $(BUILD)/kernels_embed.c
	$(CC) $(CFLAGS) -w -c -o $@ $<

# the viewer's page (web/) embedded the same way, as clnerf_embedded_webs[] (src/view/server.c)
$(BUILD)/web_embed.c: $(BUILD)/tools/embed $(WEB)
	$(BUILD)/tools/embed $@.tmp $(WEB)
	sed -e 's/clnerf_embedded_kernel/clnerf_embedded_web/g' -e 's/EmbeddedKernel/EmbeddedWebFile/g' \
	    -e 's|from kernels/|from web/|' $@.tmp >$@ && rm -f $@.tmp

$(BUILD)/web_embed.o: $(BUILD)/web_embed.c
	$(CC) $(CFLAGS) -w -c -o $@ $<

# the image module embedded the same way, as clnerf_embedded_imgmods[] (src/img/image_load.c)
$(BUILD)/img_embed.c: $(BUILD)/tools/embed $(BUILD)/img_module.so
	$(BUILD)/tools/embed $@.tmp $(BUILD)/img_module.so
	sed -e 's/clnerf_embedded_kernel/clnerf_embedded_imgmod/g' -e 's/EmbeddedKernel/EmbeddedImgModule/g' \
	    -e 's|from kernels/|from image.cpp|' $@.tmp >$@ && rm -f $@.tmp

$(BUILD)/img_embed.o: $(BUILD)/img_embed.c
	$(CC) $(CFLAGS) -w -c -o $@ $<

# ---------------------------------------------------------------------------
# tests: one cmocka binary per tests/test_*.c, linked with the library objects,
# the harness and the plain-C references in tests/ref/
$(BUILD)/tests/%: tests/%.c $(TEST_LIB) $(LIBOBJ) src/img/exports.list
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Isrc -Itests -o $@ $< $(TEST_LIB) $(LIBOBJ) $(LDFLAGS) $(LDLIBS) -lcmocka

$(BUILD)/tests/%.o: tests/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -Isrc -Itests -c -o $@ $<

tests: $(BIN) $(TEST_BINS)

test: deps
	$(MAKE) tests
	BUILD=$(BUILD) CLNERF_BIN=$(abspath $(BIN)) SANITIZE=$(SANITIZE) NO_OCLGRIND=$(NO_OCLGRIND) bash tests/run.sh

demo: deps
	$(MAKE) $(BIN)
	bash tools/demo.sh $(abspath $(BIN))

bench: $(BIN)
	./$(BIN) bench

clean:
	rm -rf build build-san clnerf

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)

# fuzzing (libFuzzer, clang): targets and rules in tests/fuzz/fuzz.mk
-include tests/fuzz/fuzz.mk
-include mk/intel.mk
