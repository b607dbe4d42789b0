#!/bin/sh
# test_browser.sh BUILD BIN - the viewer (web/) in a real browser: starts BIN/cohray-server on a
# free port with a data directory of its own (one small generated CT-like volume named ct-head,
# so the presets apply, the same placed in patient space, plus the built-in phantoms) and the
# presets of config/presets plus one of its own, drives the system Chromium through
# playwright-core (tests/browser/viewer.mjs), and runs the viewer's pure modules under Node
# (tests/browser/unit.mjs). Ends with "test_browser.sh: N passed, N failed"; exit 1 on any
# failure. Nothing is skipped: a missing Chromium or Node is installed (scripts/deps.sh) or the
# run fails. Screenshots go to tests/out/browser/.
cd "$(dirname "$0")/.." || exit 1
BIN=${2:-bin}
pass=0; fail=0
finish() {
    echo "test_browser.sh: $pass passed, $fail failed"
    [ "$fail" -eq 0 ] && [ "$pass" -gt 0 ]
    exit $?
}
die() { echo "FAIL $*"; fail=$((fail + 1)); finish; }
# Adds the counts of a script's "NAME: N passed, N failed" line (a script that printed none, or
# exited non-zero without counting a failure, counts as one failure).
count() {
    line=$(grep -E '[0-9]+ passed, [0-9]+ failed' "$1" | tail -n 1)
    p=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) passed.*/\2/'); [ -n "$p" ] || p=0
    f=$(printf '%s' "$line" | sed -E 's/^(.*[^0-9])?([0-9]+) failed.*/\2/'); [ -n "$f" ] || f=0
    if [ "$2" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
    pass=$((pass + p)); fail=$((fail + f))
}

CHROMIUM=/usr/bin/chromium
# Only what is missing: a nodejs that bundles npm has no Debian npm package beside it.
need=""
[ -x "$CHROMIUM" ] || need="chromium"
command -v node > /dev/null 2>&1 || need="$need nodejs"
command -v npm > /dev/null 2>&1 || need="$need npm"
if [ -n "$need" ]; then
    echo "test_browser.sh: installing$need"
    sh scripts/deps.sh $need
fi
[ -x "$CHROMIUM" ] || die "no $CHROMIUM (scripts/deps.sh chromium did not install it)"
command -v node > /dev/null 2>&1 || die "no node (scripts/deps.sh nodejs did not install it)"
command -v npm > /dev/null 2>&1 || die "no npm (scripts/deps.sh npm did not install it)"
[ -x "$BIN/cohray-server" ] || die "no $BIN/cohray-server (build it first)"

# playwright-core, pinned by the committed lockfile; reinstalled when the lockfile changed.
LOCK_SUM=$(sha256sum tests/browser/package-lock.json | cut -d' ' -f1)
STAMP=tests/browser/node_modules/.cohray-lock-sha256
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$LOCK_SUM" ] ||
   [ ! -f tests/browser/node_modules/playwright-core/package.json ]; then
    echo "test_browser.sh: npm ci in tests/browser"
    (cd tests/browser && PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1 npm ci --no-audit --no-fund --loglevel=error) ||
        die "npm ci in tests/browser failed"
    echo "$LOCK_SUM" > "$STAMP"
fi

T=$(mktemp -d)
SPID=""
cleanup() {
    if [ -n "$SPID" ]; then
        kill "$SPID" 2> /dev/null
        wait "$SPID" 2> /dev/null
    fi
    rm -rf "$T"
}
trap cleanup EXIT
trap 'exit 1' INT TERM
mkdir -p "$T/data" tests/out/browser

node tests/browser/unit.mjs > "$T/unit.out" 2>&1
rc=$?
cat "$T/unit.out"
count "$T/unit.out" $rc

node tests/browser/make_volume.mjs "$T/data/ct-head.nrrd" || die "cannot write the test volume"
node tests/browser/make_volume.mjs --patient "$T/data/patient.mha" || die "cannot write the patient volume"
# The presets: the repository's, plus one whose centre is off the box centre (bug: the viewer
# dropped a preset's center) on the patient volume.
mkdir -p "$T/presets"
cp config/presets/*.json "$T/presets/" || die "cannot copy config/presets"
cat > "$T/presets/patient-offset.json" << 'EOF_PRESET'
{"name": "Patient, off centre", "volume": "patient",
 "camera": {"projection": "perspective", "eye": [40, -500, 10], "center": [40, 0, 10], "up": [0, 0, 1], "fov": 30},
 "materials": [{"range": [250, 3100], "color": [1, 0.97, 0.9], "extinction": 0.08}]}
EOF_PRESET
"$BIN/cohray-server" --listen 127.0.0.1:0 --threads 2 --web-dir web --data-dir "$T/data" --presets-dir "$T/presets" \
    > "$T/server.out" 2> "$T/server.err" &
SPID=$!
# The first stdout line names the port bound (README "HTTP API").
URL=""
i=0
while [ $i -lt 100 ]; do
    URL=$(sed -n 's|^cohray-server listening on \(http://[^ ]*\)/$|\1|p' "$T/server.out" | head -n 1)
    [ -n "$URL" ] && break
    kill -0 "$SPID" 2> /dev/null || break
    sleep 0.1
    i=$((i + 1))
done
if [ -z "$URL" ]; then
    cat "$T/server.err"
    die "cohray-server did not start"
fi

start=$(date +%s)
timeout 300 node tests/browser/viewer.mjs "$URL" "$CHROMIUM" tests/out/browser > "$T/viewer.out" 2>&1
rc=$?
cat "$T/viewer.out"
[ $rc -eq 124 ] && echo "FAIL viewer.mjs timed out after 300 s"
count "$T/viewer.out" $rc
echo "test_browser.sh: browser part took $(($(date +%s) - start)) s"
if [ "$fail" -gt 0 ]; then
    echo "--- cohray-server stderr (last lines)"
    tail -n 20 "$T/server.err"
fi
finish
