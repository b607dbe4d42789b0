#!/bin/sh
# soak.sh BUILD BIN - make soak: cohray-server under a minute of mixed load, a disconnect storm,
# and valgrind memcheck over a short mixed run. A benchmark, not a test: it prints figures (and
# fails only when the server crashes or a check is off: a wrong byte, a leak, a bad exit).
#
#   1. The server (2 threads, port 0, data/) is started; the mix's requests are rendered alone
#      first, as references.
#   2. wrk (Debian's), 2 threads, 64 connections, 60 s, with bench/soak.lua: 6 in 10 requests
#      phantom:tangent 128x128 PNG, 3 in 10 ct-head 256x256 JPEG (phantom:ml when data/ has no
#      CT), 1 in 10 a bad body; beside it a client that starts a slow reference render every
#      half second and drops it after 0.3 s. Printed: requests/s, p50/p90/p99, answers by
#      status, how many 200s are byte-identical to the references, the server's RSS at the
#      start, after 10 s and at the end, and the renders cancelled.
#   3. A storm of 500 requests whose clients leave after 0.1 s, 50 at a time: the renders
#      cancelled (want all 500) and how long after the last client left the server's CPU went
#      idle (under 5 % of a core over 100 ms).
#   4. valgrind memcheck over a short mixed run (renders, bad bodies, a disconnect, a deadline,
#      a histogram, an eviction, SIGTERM). The server is started with COHRAY_IMAGE_MODULE_LAZY=1:
#      valgrind 3.19 stops with SIGILL on an rdtscp instruction in libhwy, which OpenImageIO's
#      dependencies run when the image module is loaded; without EXR or image stacks in the run
#      the module is never loaded.
# Output: bench/out/soak/ (server logs, wrk's output, valgrind's log, summary.txt).
set -u
cd "$(dirname "$0")/.."
BUILD=${1:-build}
BIN=${2:-bin}
sh scripts/deps.sh wrk valgrind curl
OUT=bench/out/soak
rm -rf "$OUT"
mkdir -p "$OUT"
SUM="$OUT/summary.txt"
say() { echo "$*" | tee -a "$SUM"; }
fail=0

# Starts the server ($@: the command), sets PID and URL.
start() {
    # Every client here is 127.0.0.1: the per-address cap must hold them all.
    "$@" --listen 127.0.0.1:0 --threads 2 --data-dir data --max-queue 256 \
        --max-connections-per-ip 1000 \
        >"$OUT/server.out" 2>>"$OUT/server.log" &
    PID=$!
    i=0
    URL=""
    while [ $i -lt 600 ] && [ -z "$URL" ]; do
        URL=$(sed -n 's|^cohray-server listening on \(http://[^ ]*\)/$|\1|p' "$OUT/server.out" 2>/dev/null | head -n 1)
        [ -z "$URL" ] && sleep 0.1
        i=$((i + 1))
    done
    [ -n "$URL" ] || { echo "soak: the server did not start (log: $OUT/server.log)"; exit 1; }
}
rss() { awk '/VmRSS/ {printf "%.0f", $2 / 1024}' "/proc/$PID/status" 2>/dev/null; }
cpu_ticks() { awk '{print $14 + $15}' "/proc/$PID/stat" 2>/dev/null; }
stat_num() { # the number at "KEY": in /api/stats (first match)
    curl -s "$URL/api/stats" | grep -o "\"$1\":[0-9.]*" | head -n 1 | cut -d: -f2
}
post() { curl -s -o "$2" -w '%{http_code}' -H 'Content-Type: application/json' \
    --data-binary "@$1" "$URL/api/render"; }

CT=ct-head
[ -f data/ct-head.nhdr ] || CT=phantom:ml
M='"materials":[{"range":[30,100],"color":[0.2,0.4,1],"extinction":0.02},{"range":[100,255],"color":[1,0.9,0.6],"opacity":0.18}]'
MCT='"materials":[{"range":[300,3000],"color":[1,0.95,0.85],"opacity":0.2}]'
k=1
for az in 0 30 60 90; do
    printf '{"volume":"phantom:tangent","width":128,"height":128,"camera":{"azimuth":%d,"elevation":20},%s}' \
        $az "$M" >"$OUT/req-$k.json"
    k=$((k + 1))
done
for az in 90 135; do
    printf '{"volume":"%s","width":256,"height":256,"format":"jpeg","camera":{"azimuth":%d,"elevation":10},%s}' \
        "$CT" $az "$MCT" >"$OUT/req-$k.json"
    k=$((k + 1))
done
SLOW='{"volume":"phantom:tangent","width":512,"height":512,"algorithm":"reference","materials":[{"range":[30,100],"color":[1,1,1],"extinction":0.02}]}'

# ---- 1, 2: the soak ----
start "$BIN/cohray-server"
for k in 1 2 3 4 5 6; do
    st=$(post "$OUT/req-$k.json" "$OUT/ref-$k.bin")
    [ "$st" = 200 ] || { echo "soak: reference $k answered $st"; fail=1; }
done
rss0=$(rss)
c0=$(stat_num cancelled)
: >"$OUT/dropper.count"
( while [ ! -f "$OUT/stop" ]; do
      curl -s -o /dev/null --max-time 0.3 -H 'Content-Type: application/json' -d "$SLOW" \
          "$URL/api/render"
      echo x >>"$OUT/dropper.count"
      sleep 0.5
  done ) &
DROP=$!
( sleep 10; rss >"$OUT/rss10" ) &
SOAK_DIR="$OUT" SOAK_CT="$CT" wrk -t2 -c64 -d60s --timeout 30s -s bench/soak.lua "$URL" \
    >"$OUT/wrk.txt" 2>&1
rss_end=$(rss)
touch "$OUT/stop"
wait $DROP
sleep 0.5
c1=$(stat_num cancelled)
drops=$(wc -l <"$OUT/dropper.count")
cat "$OUT/wrk.txt"
say "soak: wrk -t2 -c64 -d60s, mix of bench/soak.lua"
say "  $(grep '^soak-rate' "$OUT/wrk.txt")"
say "  $(grep '^soak-latency' "$OUT/wrk.txt")"
say "  $(grep '^soak-status' "$OUT/wrk.txt")"
say "  $(grep '^soak-identical' "$OUT/wrk.txt") answers byte-identical to single renders"
say "  RSS MiB: start $rss0, after 10 s $(cat "$OUT/rss10"), end $rss_end"
say "  slow renders dropped by their client: $drops, renders cancelled: $((${c1%.*} - ${c0%.*}))"
grep -q '^soak-identical: \([0-9]*\) of \1$' "$OUT/wrk.txt" || { say "soak: some answers differ"; fail=1; }

# ---- 3: the disconnect storm ----
c0=$(stat_num cancelled)
d0=$(stat_num completed)
: >"$OUT/storm.txt"
for b in $(seq 1 10); do
    pids=""
    for i in $(seq 1 50); do
        curl -s -o /dev/null -w '%{size_upload}\n' --max-time 0.1 -H 'Content-Type: application/json' \
            -d "$SLOW" "$URL/api/render" >>"$OUT/storm.txt" &
        pids="$pids $!"
    done
    wait $pids
done
sent=$(grep -c -v '^0$' "$OUT/storm.txt")
t_last=$(date +%s%N)
idle_ms=-1
prev=$(cpu_ticks)
for i in $(seq 1 100); do
    sleep 0.1
    now=$(cpu_ticks)
    if [ $((now - prev)) -le 0 ]; then # under a tick (10 ms) in 100 ms: under 10 %, idle
        idle_ms=$(( ($(date +%s%N) - t_last) / 1000000 ))
        break
    fi
    prev=$now
done
sleep 0.3
c1=$(stat_num cancelled)
d1=$(stat_num completed)
say "storm: 500 requests dropped after 0.1 s, $sent of them sent whole before their client left: $((${c1%.*} - ${c0%.*})) renders cancelled, $((${d1%.*} - ${d0%.*})) completed, CPU idle $idle_ms ms after the last client left"
kill -TERM $PID
t0=$(date +%s%N)
wait $PID
rc=$?
say "  SIGTERM: exit $rc after $(( ($(date +%s%N) - t0) / 1000000 )) ms"
[ $rc -eq 0 ] || fail=1

# ---- 4: valgrind ----
rm -f "$OUT/server.out"
COHRAY_IMAGE_MODULE_LAZY=1 start valgrind --leak-check=full --errors-for-leak-kinds=definite,indirect \
    --show-leak-kinds=definite,indirect --log-file="$OUT/valgrind.log" "$BIN/cohray-server"
for k in 1 2 3 4 5 6 1 2; do post "$OUT/req-$k.json" /dev/null >/dev/null; done
for k in 1 2 3; do
    curl -s -o /dev/null -H 'Content-Type: application/json' -d '{"volume": "phantom:t' "$URL/api/render"
done
curl -s -o /dev/null "$URL/api/render?volume=phantom:tangent&width=6%004&height=8&materials=30,100,1,1,1,w0.1"
curl -s -o /dev/null --max-time 1 -H 'Content-Type: application/json' -d "$SLOW" "$URL/api/render"
curl -s -o /dev/null -H 'Content-Type: application/json' \
    -d '{"volume":"phantom:tangent","width":256,"height":256,"algorithm":"reference","timeout_ms":300,"materials":[{"range":[30,100],"color":[1,1,1],"extinction":0.02}]}' \
    "$URL/api/render"
curl -s -o /dev/null "$URL/api/volumes/phantom:tangent/histogram?bins=64"
curl -s -o /dev/null "$URL/api/stats"
curl -s -o /dev/null -X DELETE "$URL/api/volumes/phantom:tangent"
sleep 2
kill -TERM $PID
wait $PID
rc=$?
errs=$(sed -n 's/.*ERROR SUMMARY: \([0-9]*\) errors.*/\1/p' "$OUT/valgrind.log" | tail -n 1)
lost=$(sed -n 's/.*definitely lost: \([0-9,]*\) bytes.*/\1/p' "$OUT/valgrind.log" | tail -n 1)
say "valgrind memcheck (short mixed run): exit $rc, ${errs:-?} errors, definitely lost ${lost:-0} bytes"
[ "$rc" = 0 ] && [ "${errs:-1}" = 0 ] || fail=1
exit $fail
