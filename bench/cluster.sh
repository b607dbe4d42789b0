#!/bin/sh
# cluster.sh BIN - volume-id hashing against round robin in front of a pool (make bench-cluster,
# and the end of make bench). 3 cohray-server nodes (1 thread, a 24 MiB volume cache each)
# behind nginx; a working set of 12 volumes (phantom:ml:90 .. :101, 3.8-5.4 MB each, 55 MB in
# all) larger than one node's cache and smaller than the pool's. The same 180 requests (3
# clients at once, 60 each, volumes drawn from a fixed seed) go through each balancer; printed:
# the nodes' cache hits and loads summed, the latency p50/p99 seen by the clients, and the ratios.
# Figures, not assertions (DESIGN.md "Conventions for the code").
BIN=${1:-bin}
command -v nginx >/dev/null 2>&1 || PATH="$PATH:/usr/sbin"
CL_BIN=$BIN; CL_N=3
CL_PORT=$((24000 + ($$ % 1000) * 5))
CL_NODE_ARGS="--threads 1 --cache-mib 24"
VOLS="phantom:ml:90 phantom:ml:91 phantom:ml:92 phantom:ml:93 phantom:ml:94 phantom:ml:95 phantom:ml:96 phantom:ml:97 phantom:ml:98 phantom:ml:99 phantom:ml:100 phantom:ml:101"
PER_CLIENT=60
BODY='{"width": 96, "height": 96, "camera": {"azimuth": 30}, "materials": [{"range": [0.1, 1], "color": [1, 0.8, 0.6], "opacity": 0.3}]}'
# stat PORT KEY: a cache counter of a node's /api/stats.
stat() { curl -s "http://127.0.0.1:$1/api/stats" | sed -n "s/.*\"cache\":{[^}]*\"$2\":\([0-9]*\).*/\1/p"; }
out=$(mktemp -d /tmp/cohray-bench-cluster-XXXXXX)
for bal in hash roundrobin; do
    CL_RUN=$out/$bal CL_BALANCE=$bal
    . scripts/cluster-lib.sh
    cl_start || { cl_stop; echo "bench cluster: the pool did not start"; exit 1; }
    pids=""
    for c in 1 2 3; do
        (awk -v seed="$c" -v n="$PER_CLIENT" -v vols="$VOLS" 'BEGIN { srand(seed); k = split(vols, v, " ");
              for (i = 0; i < n; i++) print v[int(rand() * k) + 1] }' |
         while read -r v; do
             curl -s -o /dev/null -w '%{time_total}\n' -X POST -H 'Content-Type: application/json' \
                 --data-binary "$BODY" "http://127.0.0.1:$CL_PORT/api/volumes/$v/render"
         done >"$CL_RUN/times$c") &
        pids="$pids $!"
    done
    for p in $pids; do wait "$p"; done
    hits=0; loads=0; per=""
    for i in 1 2 3; do
        h=$(stat $((CL_PORT + i)) hits); l=$(stat $((CL_PORT + i)) loads)
        hits=$((hits + h)); loads=$((loads + l))
        per="$per $(grep -c "127.0.0.1:$((CL_PORT + i))" "$CL_RUN/logs/access.log")/$l"
    done
    sort -n "$CL_RUN"/times? >"$CL_RUN/sorted"
    n=$(wc -l <"$CL_RUN/sorted")
    p50=$(awk -v n="$n" 'NR == int(n * 0.50 + 0.5) { printf "%.1f", $1 * 1000 }' "$CL_RUN/sorted")
    p99=$(awk -v n="$n" 'NR == int(n * 0.99 + 0.5) { printf "%.1f", $1 * 1000 }' "$CL_RUN/sorted")
    eval "h_$bal=$hits l_$bal=$loads p50_$bal=$p50 p99_$bal=$p99"
    printf '%-11s requests %3d  cache hits %3d  loads %3d  p50 %7s ms  p99 %7s ms  (requests/loads per node:%s)\n' \
        "$bal" "$n" "$hits" "$loads" "$p50" "$p99" "$per"
    cl_stop
done
awk -v lh="$l_hash" -v lr="$l_roundrobin" -v ph="$p50_hash" -v pr="$p50_roundrobin" \
    -v qh="$p99_hash" -v qr="$p99_roundrobin" 'BEGIN {
    printf "round robin / hash: loads %.2fx, p50 %.2fx, p99 %.2fx\n", lr / (lh ? lh : 1), pr / ph, qr / qh }'
rm -rf "$out"
