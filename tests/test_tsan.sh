#!/bin/sh
# test_tsan.sh BUILD BIN - the tests of the code threads share (cell classes, the occupancy map,
# pool, jobs, the cache, the server) built with ThreadSanitizer into BUILD-tsan and run; any
# report of a data race fails the run (halt_on_error). `make tsan` runs this alone; `make test`
# runs it with the other test scripts. Skipped inside `make asan` (COHRAY_SANITIZED): the plain
# run covers it, and the two sanitizers cannot share a build. Ends with "N passed, N failed".
BUILD=${1:-build}
TB="$BUILD-tsan"
TESTS="test_classes test_occupancy test_pool test_job test_cache test_server"
if [ -n "${COHRAY_SANITIZED:-}" ]; then
    echo "test_tsan.sh: covered by the plain make test (skipped under another sanitizer)"
    echo "test_tsan.sh: 0 passed, 0 failed"
    exit 0
fi
pass=0; fail=0
mkdir -p "$TB"
targets=""
for t in $TESTS; do targets="$targets $TB/tests/$t"; done
# The jobserver of an outer make is not ours: a clean sub-make.
if ! MAKEFLAGS= MFLAGS= make -s -j2 BUILD="$TB" BIN="$TB/bin" OPT="-O1 -fsanitize=thread" \
        LDFLAGS="-fsanitize=thread" COHRAY_SANITIZED=1 $targets "$TB/bin/cohray-server" \
        "$TB/bin/cohray-render" "$TB/bin/cohray-image.so" \
        >"$TB/build.log" 2>&1; then
    tail -n 30 "$TB/build.log"
    echo "FAIL test_tsan: the ThreadSanitizer build failed (log: $TB/build.log)"
    echo "test_tsan.sh: 0 passed, 1 failed"
    exit 1
fi
for t in $TESTS; do
    out=$(COHRAY_BIN="$TB/bin" TSAN_OPTIONS="halt_on_error=1 second_deadlock_stack=1" \
          COHRAY_SANITIZED=1 timeout 900 "$TB/tests/$t" 2>&1); rc=$?
    if [ $rc -eq 0 ]; then
        pass=$((pass + 1))
    else
        fail=$((fail + 1))
        printf '%s\n' "$out" | tail -n 40
        echo "FAIL test_tsan: $t under ThreadSanitizer (exit $rc)"
    fi
done
echo "test_tsan.sh: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
