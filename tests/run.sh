#!/bin/sh
# run.sh BUILD BIN - runs every test binary and script, then prints the total as
# "N passed, N failed". Exit status 1 if anything failed.
BUILD=${1:-build}
BIN=${2:-bin}
export COHRAY_BIN="$BIN"
pass=0; fail=0; broken=""
mkdir -p tests/out
for t in "$BUILD"/tests/test_*; do
    [ -x "$t" ] || continue
    case "$t" in *.o|*.d) continue;; esac
    # A hung test (a deadlock) must fail the run, not stall it.
    out=$(timeout 600 "$t" 2>&1); rc=$?
    [ $rc -eq 124 ] && out="$out
$(basename "$t"): timed out after 600 s"
    printf '%s\n' "$out" | tail -n 40
    line=$(printf '%s\n' "$out" | grep -E '[0-9]+ passed, [0-9]+ failed' | tail -n 1)
    p=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) passed.*/\2/')
    f=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) failed.*/\2/')
    [ -n "$p" ] || p=0
    [ -n "$f" ] || f=0
    if [ $rc -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi   # crashed or exited non-zero
    [ $rc -ne 0 ] && broken="$broken $(basename "$t")"
    pass=$((pass + p)); fail=$((fail + f))
done
for s in tests/test_*.sh; do
    [ -f "$s" ] || continue
    out=$(timeout 900 sh "$s" "$BUILD" "$BIN" 2>&1); rc=$?
    printf '%s\n' "$out" | tail -n 40
    line=$(printf '%s\n' "$out" | grep -E '[0-9]+ passed, [0-9]+ failed' | tail -n 1)
    p=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) passed.*/\2/'); [ -n "$p" ] || p=0
    f=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) failed.*/\2/'); [ -n "$f" ] || f=0
    if [ $rc -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
    [ $rc -ne 0 ] && broken="$broken $(basename "$s")"
    pass=$((pass + p)); fail=$((fail + f))
done
[ -n "$broken" ] && echo "failing:$broken"
echo "total: $pass passed, $fail failed"
[ "$fail" -eq 0 ] && [ "$pass" -gt 0 ]
