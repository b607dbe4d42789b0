#!/bin/sh
# test_cluster.sh BUILD BIN - the pool of `make cluster` on loopback: 3 cohray-server nodes behind
# nginx (scripts/nginx-conf.sh, hashing on the volume id), and one more node alone to compare
# with. Checks: the same request gives byte-identical images through nginx and from the single
# node (PNG bytes compared exactly: the renderer is deterministic, so no tolerance); each volume
# is loaded on exactly one node (their /api/volumes); a node killed (SIGKILL) while requests are
# in flight loses none (each is answered 200, by another node, with the single node's bytes);
# the node restarted rejoins (it loads and answers its volumes again). Prints "N passed, N failed".
BIN=${2:-bin}
command -v nginx >/dev/null 2>&1 || PATH="$PATH:/usr/sbin"
pass=0; fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }
check() { _m=$1; shift; if "$@"; then ok; else bad "$_m"; fi; }

CL_BIN=$BIN; CL_N=3
CL_PORT=$((20000 + ($$ % 2000) * 5))
CL_RUN=$(mktemp -d /tmp/cohray-cluster-XXXXXX)
CL_NODE_ARGS="--threads 1 --cache-mib 256"
. scripts/cluster-lib.sh
SINGLE=$((CL_PORT + 4))
single_pid=""
cleanup() {
    cl_stop
    [ -n "$single_pid" ] && { kill "$single_pid" 2>/dev/null; wait "$single_pid" 2>/dev/null; }
    rm -rf "$CL_RUN"
}
trap cleanup EXIT
if ! command -v nginx >/dev/null 2>&1; then
    bad "nginx not installed (make deps)"; echo "test_cluster: $pass passed, $fail failed"; exit 1
fi
"$BIN/cohray-server" --listen "127.0.0.1:$SINGLE" $CL_NODE_ARGS >"$CL_RUN/logs/single.log" 2>&1 &
single_pid=$!
if ! cl_wait_health "$SINGLE" || ! cl_start; then
    bad "the pool did not start"; tail -5 "$CL_RUN"/logs/*; echo "test_cluster: $pass passed, $fail failed"; exit 1
fi

VOLS="phantom:ml:40 phantom:ml:41 phantom:ml:42 phantom:ml:43 phantom:tangent:40 phantom:tangent:41 phantom:nested:40 phantom:nested:41"
MATS='"materials": [{"range": [0.1, 1], "color": [1, 0.8, 0.6], "opacity": 0.3}]'
# body W H [VOLUME]: a render body, with the volume when given.
body() {
    if [ -n "${3:-}" ]; then printf '{"volume": "%s", "width": %d, "height": %d, "camera": {"azimuth": 30, "elevation": 20}, %s}' "$3" "$1" "$2" "$MATS"
    else printf '{"width": %d, "height": %d, "camera": {"azimuth": 30, "elevation": 20}, %s}' "$1" "$2" "$MATS"; fi
}
# post PORT PATH BODY OUT: the status, the image in OUT, the headers in OUT.h.
post() { curl -s --max-time 60 -o "$4" -D "$4.h" -w '%{http_code}' -H 'Content-Type: application/json' --data-binary "$3" "http://127.0.0.1:$1$2"; }
D=$CL_RUN/img; mkdir -p "$D"

# 1. The same bytes through nginx (the id route, and GET with volume=) as from the single node.
for v in $VOLS; do
    s1=$(post "$SINGLE" /api/render "$(body 64 48 "$v")" "$D/$v.single")
    s2=$(post "$CL_PORT" "/api/volumes/$v/render" "$(body 64 48)" "$D/$v.pool")
    check "$v: status single $s1, pool $s2" [ "$s1" = 200 ] && [ "$s2" = 200 ]
    check "$v: pool image differs from the single node's" cmp -s "$D/$v.single" "$D/$v.pool"
done
q="width=64&height=48&azimuth=30&elevation=20&materials=0.1,1,1,0.8,0.6,0.3"
curl -s -o "$D/get.pool" "http://127.0.0.1:$CL_PORT/api/render?volume=phantom:ml:40&$q"
curl -s -o "$D/get.single" "http://127.0.0.1:$SINGLE/api/render?volume=phantom:ml:40&$q"
check "GET /api/render through nginx differs from the single node" cmp -s "$D/get.pool" "$D/get.single"
check "GET and POST differ" cmp -s "$D/get.pool" "$D/phantom:ml:40.pool"
check "no X-Cohray-Stats through nginx" grep -qi '^X-Cohray-Stats: {' "$D/phantom:ml:40.pool.h"
s=$(post "$CL_PORT" /api/volumes/phantom:ml:40/render "$(body 8 8 phantom:ml:41)" "$D/mismatch")
check "a body naming another volume: $s, not a 400 naming volume" grep -q '"field":"volume"' "$D/mismatch"

# 2. Each volume on exactly one node; the volumes spread over more than one node.
for i in 1 2 3; do cl_loaded $((CL_PORT + i)) >"$CL_RUN/loaded$i"; done
used=0
for i in 1 2 3; do [ -s "$CL_RUN/loaded$i" ] && used=$((used + 1)); done
for v in $VOLS; do
    n=$(cat "$CL_RUN"/loaded1 "$CL_RUN"/loaded2 "$CL_RUN"/loaded3 | grep -cx "$v")
    check "$v loaded on $n nodes, not 1" [ "$n" = 1 ]
done
check "all volumes on $used node(s): hashing spread nothing" [ "$used" -ge 2 ]
echo "cluster: volumes per node: $(wc -l <"$CL_RUN/loaded1") $(wc -l <"$CL_RUN/loaded2") $(wc -l <"$CL_RUN/loaded3")"

# POST /api/render (the id only in the body) works through nginx too (on
# any node: its key is the request's own).
s=$(post "$CL_PORT" /api/render "$(body 64 48 phantom:ml:41)" "$D/plain")
check "POST /api/render through nginx: $s or other bytes" cmp -s "$D/plain" "$D/phantom:ml:41.single"

# 3. The node holding most volumes is killed while 24 renders are in flight (1 thread per node:
# they queue). Every one must be answered 200 with the single node's bytes.
victim=1
for i in 2 3; do [ "$(wc -l <"$CL_RUN/loaded$i")" -gt "$(wc -l <"$CL_RUN/loaded$victim")" ] && victim=$i; done
for v in $VOLS; do post "$SINGLE" /api/render "$(body 320 320 "$v")" "$D/$v.big.single" >/dev/null; done
: >"$CL_RUN/statuses"
k=0; pids=""
for r in 1 2 3; do
    for v in $VOLS; do
        k=$((k + 1))
        (s=$(post "$CL_PORT" "/api/volumes/$v/render" "$(body 320 320)" "$D/big.$k"); echo "$k $v $s" >>"$CL_RUN/statuses") &
        pids="$pids $!"
    done
done
sleep 0.3
cl_node_kill "$victim" KILL
for p in $pids; do wait "$p"; done
n200=$(grep -c ' 200$' "$CL_RUN/statuses")
check "killed node $victim mid-requests: $n200 of 24 answered 200" [ "$n200" = 24 ]
same=0
while read -r k v s; do cmp -s "$D/big.$k" "$D/$v.big.single" && same=$((same + 1)); done <"$CL_RUN/statuses"
check "after the kill: $same of 24 images equal the single node's" [ "$same" = 24 ]
retried=$(grep -c 'upstream=[^ ]*, ' "$CL_RUN/logs/access.log")
echo "cluster: node $victim killed with renders in flight; $retried requests retried on another node"
check "no request was retried: the kill hit none in flight" [ "$retried" -ge 1 ]

# 4. Restarted, the node rejoins: once nginx's fail_timeout (3 s) has passed it gets its volumes
# back (waited for up to 20 s: a loaded machine starts the node slowly).
check "node $victim did not restart" cl_node_start "$victim"
vport=$((CL_PORT + victim))
back=0
t=0
while [ "$t" -lt 40 ]; do
    t=$((t + 1))
    for v in $(cat "$CL_RUN/loaded$victim"); do
        post "$CL_PORT" "/api/volumes/$v/render" "$(body 16 16)" "$D/rejoin" >/dev/null
        grep -qi "^X-Cohray-Upstream: 127.0.0.1:$vport" "$D/rejoin.h" && back=1
    done
    [ "$back" = 1 ] && break
    sleep 0.5
done
check "restarted node $victim answered none of its volumes within 20 s" [ "$back" = 1 ]
# Back in the ring: every one of its volumes now goes to it.
for v in $(cat "$CL_RUN/loaded$victim"); do
    post "$CL_PORT" "/api/volumes/$v/render" "$(body 16 16)" "$D/rejoin" >/dev/null
    grep -qi "^X-Cohray-Upstream: 127.0.0.1:$vport" "$D/rejoin.h" || bad "$v not answered by node $victim after it rejoined"
done
for v in $(cat "$CL_RUN/loaded$victim"); do
    # It may also still sit on the node that stood in for it (that one keeps it cached).
    cl_loaded "$vport" | grep -qx "$v" || bad "$v is not back on node $victim"
done
[ "$fail" -gt 0 ] && tail -n 5 "$CL_RUN"/logs/error.log
echo "test_cluster: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
