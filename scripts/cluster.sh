#!/bin/sh
# cluster.sh BIN N PORT - `make cluster`: N cohray-server nodes and nginx in front of them on
# loopback (nginx on PORT, node i on PORT+i), in the foreground; prints the one URL to use.
# The config nginx runs is written by scripts/nginx-conf.sh: config/nginx/cluster.conf for the
# defaults (3 nodes, port 8080: the file in git, rewritten the same), else
# config/nginx/cluster-N<N>-<PORT>.conf (not in git).
# Ctrl-C stops them all. Extra node flags: CLUSTER_NODE_ARGS (e.g. "--cache-mib 256").
set -u
CL_BIN=${1:-bin}; CL_N=${2:-3}; CL_PORT=${3:-8080}
CL_RUN=build/cluster
CL_CONF=config/nginx/cluster.conf
[ "$CL_N" = 3 ] && [ "$CL_PORT" = 8080 ] || CL_CONF=config/nginx/cluster-N$CL_N-$CL_PORT.conf
CL_NODE_ARGS=${CLUSTER_NODE_ARGS:-}
command -v nginx >/dev/null 2>&1 || PATH="$PATH:/usr/sbin"
. scripts/cluster-lib.sh
trap 'cl_stop; exit 0' INT TERM
if ! cl_start; then cl_stop; exit 1; fi
echo "cohray pool: $CL_N nodes on 127.0.0.1:$((CL_PORT + 1))..$((CL_PORT + CL_N)), nginx config $CL_CONF"
echo "open http://127.0.0.1:$CL_PORT/   (Ctrl-C stops all)"
# Health: every 5 s each node's /api/health; a node that no longer answers is reported (nginx
# itself takes a failing node out on its first failed request, see the config).
while :; do
    sleep 5 &
    wait $!
    i=1
    while [ "$i" -le "$CL_N" ]; do
        curl -sf -o /dev/null --max-time 2 "http://127.0.0.1:$((CL_PORT + i))/api/health" ||
            echo "cluster: node $i (port $((CL_PORT + i))) fails its health check" >&2
        i=$((i + 1))
    done
done
