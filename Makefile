# cohray - volume render server. `make` builds bin/; see README.md for every target.
CC      ?= cc
CXX     ?= c++
# -ffp-contract=off: no multiply-add is fused (GCC's -std=c11 fuses none anyway, clang would),
# so that the code built for x86-64-v3 and AVX-512 (core/modes.c's second build, the batch
# kernels) gives the images of the x86-64 build bit for bit.
# -O3: the images are bit-identical to -O2's (no fast-math, no contraction) and
# bench/ab.py measured 0.91-0.96 of -O2's time on the CT scenes and the shaded presets, 0.94-0.99
# on the MRI. core/modes.c stays at -O2 (below): at -O3 the CT MIP took 1.10x the time, twice.
OPT     ?= -O3
CFLAGS  += -std=c11 -ffp-contract=off $(OPT) -g -Wall -Wextra -pthread -D_GNU_SOURCE -MMD -MP \
           -I/usr/include/nifti
CXXFLAGS+= -std=c++17 $(OPT) -g -Wall -Wextra -pthread -MMD -MP
# dcmtk: core/dicom_load.cpp (dcmdata, plus the JPEG, JPEG-LS and RLE decoders it registers).
DCMTK_LIBS := -ldcmjpeg -lijg8 -lijg12 -lijg16 -ldcmjpls -ldcmtkcharls -ldcmimage -ldcmimgle \
              -ldcmdata -loflog -lofstd
# OpenImageIO is not linked into the programs: it lives in the image module (below), opened
# with dlopen when first needed; PNG and JPEG go through libpng and libjpeg (proto/encode.h).
LDLIBS  += -lmicrohttpd -lteem -lnifti2 -lznz -lcjson -lpng16 -ljpeg \
           $(DCMTK_LIBS) -lz -lm -lpthread -lstdc++
BUILD   ?= build
BIN     ?= bin

CORE_SRC  := $(wildcard core/*.c)
CORE_CXX  := $(wildcard core/*.cpp)
PROTO_SRC := $(wildcard proto/*.c)
PROTO_CXX := $(filter-out proto/encode_oiio.cpp,$(wildcard proto/*.cpp))
SERVER_LIB_SRC := $(filter-out server/main.c server/render_main.c server/fault_wrap.c server/mpi_main.c server/mpi_comm.c,$(wildcard server/*.c))
# The server's allocations pass through server/fault_wrap.c (fault.h: failure injection for the
# fault tests, armed only by COHRAY_FAULT_ALLOC).
FAULT_WRAP := -Wl,--wrap=malloc,--wrap=calloc,--wrap=realloc

LIB_OBJ := $(CORE_SRC:%.c=$(BUILD)/%.o) $(CORE_CXX:%.cpp=$(BUILD)/%.o) $(PROTO_SRC:%.c=$(BUILD)/%.o) \
           $(PROTO_CXX:%.cpp=$(BUILD)/%.o) $(SERVER_LIB_SRC:%.c=$(BUILD)/%.o)
MODES_V3 := $(BUILD)/core/modes_v3.o
LIB_OBJ += $(MODES_V3)
LIB     := $(BUILD)/libcohray.a

TEST_SRC  := $(wildcard tests/test_*.c)
TEST_BIN  := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
BENCH_SRC := $(wildcard bench/*.c)
BENCH_BIN := $(BENCH_SRC:bench/%.c=$(BUILD)/bench/%)
PROGS     := $(BIN)/cohray-render $(BIN)/cohray-server $(BIN)/cohray-mpi
# The image module: proto/encode_oiio.cpp and OpenImageIO as a shared object beside the programs,
# opened by proto/encode.c on first use. Its objects are built position-independent with the
# build's own flags (so build-asan/ gets a sanitized module), and every symbol but the module's
# entry point is hidden. encode.c learns the module's absolute path at build time.
MODULE      := $(BIN)/cohray-image.so
MODULE_OBJ  := $(BUILD)/module/proto/encode_oiio.o
MODULE_LIBS := -lOpenImageIO -lOpenImageIO_Util

.PHONY: all deps data test asan tsan bench bench-cluster bench-mpi bench-peer soak run cluster format lint clean
# Keep the objects of tests and benchmarks (intermediate files make would delete).
.SECONDARY:
all: $(PROGS) $(MODULE) $(TEST_BIN) $(BENCH_BIN)

deps:
	@sh scripts/deps.sh

$(BUILD)/%.o: %.c | deps
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/%.o: %.cpp | deps
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(BUILD)/core/modes.o: OPT := $(subst -O3,-O2,$(OPT))
# core/modes.c a second time, for x86-64-v3 (AVX2, BMI2), its ray functions named *_v3, which
# render.c calls where the CPU runs them (rc_frame.simd); the images are bit-identical
# (-ffp-contract=off). At -O3, which is slower than -O2 for the first build but not here:
# bench/ab.py, 1 thread, 384^2, against the first build alone: CT MIP 0.83-0.89, MinIP 0.89,
# average 0.94, isosurfaces 0.93-0.99.
MODES_V3_FLAGS := -DMODES_V3 -march=x86-64-v3
$(MODES_V3): core/modes.c | deps
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) $(MODES_V3_FLAGS) -c $< -o $@
$(BUILD)/proto/encode.o: CFLAGS += -DCOHRAY_IMAGE_MODULE_PATH='"$(abspath $(MODULE))"'
$(BUILD)/module/%.o: %.cpp | deps
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fPIC -fvisibility=hidden -c $< -o $@
$(MODULE): $(MODULE_OBJ)
	@mkdir -p $(BIN)
	$(CXX) $(OPT) -g -pthread -shared -Wl,--no-undefined $^ -o $@ $(LDFLAGS) $(MODULE_LIBS)

$(LIB): $(LIB_OBJ)
	@rm -f $@
	ar rcs $@ $^

$(BIN)/cohray-render: $(BUILD)/server/render_main.o $(LIB)
	@mkdir -p $(BIN)
	$(CC) $(CFLAGS) $^ -o $@ $(LDFLAGS) $(LDLIBS)

$(BIN)/cohray-server: $(BUILD)/server/main.o $(BUILD)/server/fault_wrap.o $(LIB)
	@mkdir -p $(BIN)
	$(CC) $(CFLAGS) $^ -o $@ $(LDFLAGS) $(FAULT_WRAP) $(LDLIBS)

# cohray-mpi: sort-last over MPI (OpenMPI's wrapper flags, read when the recipe runs, after
# deps); server/mpi_comm.c is the only file that sees mpi.h.
MPI_CFLAGS = $(shell mpicc --showme:compile)
MPI_LIBS   = $(shell mpicc --showme:link)
$(BUILD)/server/mpi_comm.o: CFLAGS += $(MPI_CFLAGS)
$(BIN)/cohray-mpi: $(BUILD)/server/mpi_main.o $(BUILD)/server/mpi_comm.o $(LIB)
	@mkdir -p $(BIN)
	$(CC) $(CFLAGS) $^ -o $@ $(LDFLAGS) $(LDLIBS) $(MPI_LIBS)

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(LIB)
	$(CC) $(CFLAGS) $^ -o $@ $(LDFLAGS) $(LDLIBS)
$(BUILD)/bench/%: $(BUILD)/bench/%.o $(LIB)
	$(CC) $(CFLAGS) $^ -o $@ $(LDFLAGS) $(LDLIBS)

test: all data
	@sh tests/run.sh $(BUILD) $(BIN)

# The same tests under AddressSanitizer + UndefinedBehaviorSanitizer, in their own build tree.
# tests/lsan.supp: what third-party libraries keep until exit (explained there).
asan: | deps
	LSAN_OPTIONS="suppressions=$(CURDIR)/tests/lsan.supp:print_suppressions=0" \
	$(MAKE) BUILD=build-asan BIN=build-asan/bin OPT="-O1 -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined" \
	    LDFLAGS="-fsanitize=address,undefined" COHRAY_SANITIZED=1 test

# The tests of the code threads share under ThreadSanitizer, in build-tsan/ (make test runs
# them too, through tests/test_tsan.sh).
tsan: | deps
	@sh tests/test_tsan.sh $(BUILD) $(BIN)

# libFuzzer targets for the header parsers (tests/fuzz/fuzz_*.c), built with clang into
# $(BUILD)/fuzz with their own objects (the gcc build is untouched); tests/test_fuzz.sh runs them.
# The image module's code is linked in, not opened (COHRAY_IMAGE_STATIC), so it is instrumented.
FUZZ_CC    ?= clang
FUZZ_SAN   := -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer
FUZZ_CFLAGS := -std=c11 -ffp-contract=off -O1 -g -pthread -D_GNU_SOURCE -I/usr/include/nifti $(FUZZ_SAN) \
               -fsanitize=fuzzer-no-link -MMD -MP
FUZZ_CXX   ?= clang++
FUZZ_CXXFLAGS := -std=c++17 -O1 -g -pthread $(FUZZ_SAN) -fsanitize=fuzzer-no-link -MMD -MP
FUZZ_LIBS  := -lteem -lnifti2 -lznz -lcjson -lpng16 -ljpeg $(MODULE_LIBS) $(DCMTK_LIBS) \
              -lz -lm -lpthread -lstdc++
FUZZ_DIR   := $(BUILD)/fuzz
FUZZ_NAMES := nrrd mhd nifti dicom stack request config
FUZZ_BIN   := $(FUZZ_NAMES:%=$(FUZZ_DIR)/fuzz_%)
FUZZ_OBJ   := $(patsubst %.c,$(FUZZ_DIR)/obj/%.o,$(CORE_SRC) proto/request.c proto/config.c proto/text.c \
                proto/encode.c proto/encode_png.c proto/encode_jpeg.c) \
              $(patsubst %.cpp,$(FUZZ_DIR)/obj/%.o,$(CORE_CXX) proto/encode_oiio.cpp) \
              $(FUZZ_DIR)/obj/core/modes_v3.o
.PHONY: fuzz
fuzz: $(FUZZ_BIN)
$(FUZZ_DIR)/obj/proto/encode.o: FUZZ_CFLAGS += -DCOHRAY_IMAGE_STATIC
$(FUZZ_DIR)/obj/%.o: %.c | deps
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) -c $< -o $@
$(FUZZ_DIR)/obj/core/modes_v3.o: core/modes.c | deps
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_CFLAGS) $(MODES_V3_FLAGS) -c $< -o $@
$(FUZZ_DIR)/obj/%.o: %.cpp | deps
	@mkdir -p $(dir $@)
	$(FUZZ_CXX) $(FUZZ_CXXFLAGS) -c $< -o $@
$(FUZZ_DIR)/libfuzzcohray.a: $(FUZZ_OBJ)
	@rm -f $@
	ar rcs $@ $^
$(FUZZ_DIR)/fuzz_%: $(FUZZ_DIR)/obj/tests/fuzz/fuzz_%.o $(FUZZ_DIR)/libfuzzcohray.a
	$(FUZZ_CXX) $(FUZZ_SAN) -fsanitize=fuzzer $^ -o $@ $(FUZZ_LIBS)

# Real volumes from Debian packages, prepared once into data/ (not in git).
data:
	@sh scripts/prepare-data.sh data

bench: all data
	@sh bench/run.sh $(BUILD) $(BIN)

# Volume-id hashing against round robin in front of 3 nodes (bench/cluster.sh; make bench ends
# with it too).
bench-cluster: $(PROGS) | deps
	@sh bench/cluster.sh $(BIN)

# cohray-mpi's time per frame against the rank count, and the compositing's share
# (bench/mpi.sh; make bench runs it too).
bench-mpi: $(PROGS) data
	@sh bench/mpi.sh $(BIN)

# cohray-server under a minute of mixed load (wrk), a disconnect storm and valgrind memcheck over
# a short mixed run (bench/soak.sh; installs wrk and valgrind). A benchmark: make test does not
# run it.
soak: all data
	@sh bench/soak.sh $(BUILD) $(BIN)

# cohray against VTK's CPU ray caster on the same scenes (bench/peer-scenes.json); installs VTK,
# numpy and Xvfb on first use. Not part of make test. PEER_ARGS passes options to bench/peer.py
# (e.g. PEER_ARGS="--only mri --runs 3").
bench-peer: all data
	@sh bench/peer.sh $(BIN) $(PEER_ARGS)

# The server on the default config (config/cohray.json), in the foreground: it prints its URL
# and a curl command that renders a phantom. Ctrl-C stops it.
run: $(PROGS) data
	$(BIN)/cohray-server

# N cohray-server nodes behind nginx on loopback (README "A pool of nodes behind nginx"), in the
# foreground: nginx on CLUSTER_PORT, node i on CLUSTER_PORT+i; Ctrl-C stops them all.
N ?= 3
CLUSTER_PORT ?= 8080
cluster: $(PROGS) data
	@sh scripts/cluster.sh $(BIN) $(N) $(CLUSTER_PORT)

format:
	clang-format -i core/*.[ch] core/*.cpp proto/*.[ch] proto/*.cpp server/*.[ch] tests/*.[ch] \
	    tests/fuzz/*.c bench/*.[ch]

lint: | deps
	cppcheck --quiet --error-exitcode=1 --enable=warning,performance,portability \
	    --inline-suppr --std=c11 -D__GNUC__ --suppress=missingIncludeSystem core proto server tests bench

clean:
	rm -rf build build-asan build-tsan bin

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
