#!/bin/sh
# test_fuzz.sh BUILD BIN - a short libFuzzer run of every header-parser target (tests/fuzz/):
# builds them with `make fuzz` into BUILD/fuzz (clang; a missing clang or fuzzer runtime that
# scripts/deps.sh cannot install is a failure, never a skip), writes the seed corpus
# (tests/fuzz/seeds.sh), then runs each target for a few seconds on BUILD/fuzz/corpus/<target>.
# One pass per target that ran to the end, one failure per crash (its reproducer path is
# printed: rerun with `BUILD/fuzz/fuzz_<target> FILE`). Ends with "N passed, N failed".
BUILD=${1:-build}
FDIR="$BUILD/fuzz"
TARGETS="nrrd mhd nifti dicom stack request config"
SECS=${FUZZ_SECS:-8}
pass=0; fail=0

die() {
    echo "FAIL test_fuzz: $*"
    echo "test_fuzz.sh: 0 passed, 1 failed"
    exit 1
}

command -v clang >/dev/null 2>&1 || sh scripts/deps.sh || die "clang missing and scripts/deps.sh could not install it"
# The jobserver of an outer make (make test / make asan) is not ours: a clean sub-make.
mkdir -p "$FDIR" || die "cannot create $FDIR"
MAKEFLAGS= MFLAGS= make -s -j2 BUILD="$BUILD" fuzz >"$FDIR/build.log" 2>&1 || {
    tail -n 30 "$FDIR/build.log"
    command -v clang >/dev/null 2>&1 || die "clang not installed (needs packages clang libclang-rt-14-dev)"
    ls /usr/lib/llvm-*/lib/clang/*/lib/linux/libclang_rt.fuzzer-x86_64.a >/dev/null 2>&1 ||
        die "libFuzzer runtime missing (package libclang-rt-14-dev)"
    die "make fuzz failed (log: $FDIR/build.log)"
}
sh tests/fuzz/seeds.sh "$FDIR" || die "seed corpus generation failed"

# The loaders' temp files, and anything a crash leaves behind, stay in the build tree.
mkdir -p "$FDIR/tmp" "$FDIR/artifacts"
TMPDIR=$(cd "$FDIR/tmp" && pwd); export TMPDIR
# Known leaks inside libteem (see the file), not in cohray's code.
LSAN_OPTIONS="suppressions=$(pwd)/tests/fuzz/lsan.supp:print_suppressions=0"; export LSAN_OPTIONS

run_one() { # target: runs it, log in $FDIR/log/<target>.log, exit status in .rc
    mkdir -p "$FDIR/log"
    # libteem has no frame pointers: without the slow unwinder a leak's stack stops inside it,
    # and the lsan.supp entry (which names a frame further up) cannot match.
    asan=""
    [ "$1" = nrrd ] && asan="fast_unwind_on_malloc=0"
    ASAN_OPTIONS="$asan" "$FDIR/fuzz_$1" -max_total_time="$SECS" -rss_limit_mb=2048 -max_len=65536 -timeout=10 \
        -print_final_stats=1 -artifact_prefix="$FDIR/artifacts/$1-" "$FDIR/corpus/$1" \
        </dev/null >"$FDIR/log/$1.log" 2>&1
    echo $? >"$FDIR/log/$1.rc"
}

# Two at a time (the machine budget is 2 cores; libFuzzer's time limit is wall time).
set -- $TARGETS
while [ $# -gt 0 ]; do
    run_one "$1" &
    if [ $# -gt 1 ]; then run_one "$2" & shift; fi
    shift
    wait
done
# libFuzzer ends on its time limit without running atexit handlers: drop the temp files.
rm -rf "$TMPDIR"/cohray-fuzz-*

for t in $TARGETS; do
    log="$FDIR/log/$t.log"
    rc=$(cat "$FDIR/log/$t.rc" 2>/dev/null || echo 99)
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -n 1)
    done_line=$(grep -E '^Done [0-9]+ runs' "$log" | tail -n 1)
    if [ "$rc" -eq 0 ] && [ -n "$done_line" ]; then
        echo "ok   fuzz_$t: ${runs:-?} executions, no crash ($done_line)"
        pass=$((pass + 1))
    else
        repro=$(sed -n 's/.*Test unit written to \(.*\)$/\1/p' "$log" | tail -n 1)
        echo "FAIL fuzz_$t: exit $rc after ${runs:-?} executions"
        grep -E '^(==[0-9]+==ERROR|SUMMARY|.*runtime error)' "$log" | head -n 5
        grep -E '^ +#[0-9]+ ' "$log" | head -n 12
        if [ -n "$repro" ]; then
            echo "  reproducer: $repro (rerun: $FDIR/fuzz_$t $repro)"
        else
            tail -n 20 "$log"
        fi
        fail=$((fail + 1))
    fi
done
echo "test_fuzz.sh: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
