#!/bin/sh
# test_data.sh BUILD BIN - make data when the disk fills up: scripts/prepare-data.sh run into a
# fresh directory with the file size limited (ulimit -f: writes past it fail, as on a full disk)
# must fail and leave no partial file under a final name; run again without the limit it must
# finish, with files identical to data/'s (when prepared). Ends with "N passed, N failed".
pass=0; fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL test_data: $*"; }
D=$(mktemp -d)
trap 'rm -rf "$D"' EXIT
# 4000 blocks (2 or 4 MB, as the shell counts them): the MRI (3.5 MB) may fit, the CT (14 MB) not.
for limit in 1000 4000; do
    rm -rf "$D/data"
    if (ulimit -f $limit && trap '' XFSZ && sh scripts/prepare-data.sh "$D/data") >"$D/log" 2>&1; then
        bad "limit $limit: prepare-data.sh succeeded with writes failing"
    else
        ok
    fi
    partial=""
    for f in mri-head.nii.gz ct-head.raw ct-head.nhdr; do
        [ -f "$D/data/$f" ] || continue
        [ -f "data/$f" ] && ! cmp -s "$D/data/$f" "data/$f" && partial="$partial $f"
    done
    [ -z "$(ls -A "$D/data" 2>/dev/null | grep '^\.')" ] || partial="$partial (temporary files left)"
    [ -z "$partial" ] && ok || bad "limit $limit: partial files left:$partial"
    # The header is what makes a run skip the CT: never without its whole data file.
    if [ -f "$D/data/ct-head.nhdr" ] && ! cmp -s "$D/data/ct-head.raw" data/ct-head.raw; then
        bad "limit $limit: ct-head.nhdr written before ct-head.raw was whole"
    else
        ok
    fi
done
if sh scripts/prepare-data.sh "$D/data" >"$D/log" 2>&1; then ok; else bad "the run after the failures: $(tail -n 3 "$D/log")"; fi
for f in mri-head.nii.gz ct-head.raw ct-head.nhdr; do
    if [ ! -f "data/$f" ] || cmp -s "$D/data/$f" "data/$f"; then ok; else bad "$f differs from data/$f"; fi
done
echo "test_data.sh: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
