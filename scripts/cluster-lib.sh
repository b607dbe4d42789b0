# cluster-lib.sh - sourced (not run) by scripts/cluster.sh, tests/test_cluster.sh and
# bench/cluster.sh: starts and stops the cohray-server nodes and nginx of a pool on loopback.
# Set before sourcing: CL_BIN (the programs' directory), CL_RUN (a run directory, created),
# CL_PORT (nginx listens there; node i on CL_PORT+i), CL_N (nodes). Optional: CL_NODE_ARGS
# (extra cohray-server flags), CL_BALANCE (hash | roundrobin). Each process's pid is kept in
# CL_RUN/*.pid; only those pids are ever signalled.
CL_BALANCE=${CL_BALANCE:-hash}
CL_NODE_ARGS=${CL_NODE_ARGS:-}
mkdir -p "$CL_RUN/logs" "$CL_RUN/tmp"

# cl_wait_health PORT [TRIES]: 0 once GET /api/health answers 200 (tries every 0.1 s).
cl_wait_health() {
    _t=${2:-100}
    while [ "$_t" -gt 0 ]; do
        curl -sf -o /dev/null --max-time 1 "http://127.0.0.1:$1/api/health" && return 0
        sleep 0.1
        _t=$((_t - 1))
    done
    return 1
}

# cl_node_start I: node I (1..N) in the background, waits for its health check.
cl_node_start() {
    # shellcheck disable=SC2086
    "$CL_BIN/cohray-server" --listen "127.0.0.1:$((CL_PORT + $1))" $CL_NODE_ARGS \
        >>"$CL_RUN/logs/node$1.log" 2>&1 &
    echo $! >"$CL_RUN/node$1.pid"
    cl_wait_health $((CL_PORT + $1)) || { echo "cluster: node $1 did not come up" >&2; return 1; }
}

# cl_node_kill I [SIGNAL]: signals node I (default KILL) and waits for it to be gone.
cl_node_kill() {
    _pid=$(cat "$CL_RUN/node$1.pid" 2>/dev/null) || return 0
    kill "-${2:-KILL}" "$_pid" 2>/dev/null
    wait "$_pid" 2>/dev/null
    rm -f "$CL_RUN/node$1.pid"
}

# cl_nginx_start: writes the config (CL_CONF, default CL_RUN/nginx.conf) and starts nginx.
cl_nginx_start() {
    CL_CONF=${CL_CONF:-$CL_RUN/nginx.conf}
    sh scripts/nginx-conf.sh "$CL_N" "$CL_PORT" "127.0.0.1:$CL_PORT" "$CL_BALANCE" >"$CL_CONF"
    nginx -p "$CL_RUN" -e "$CL_RUN/logs/error.log" -c "$(cd "$(dirname "$CL_CONF")" && pwd)/$(basename "$CL_CONF")" \
        -g 'daemon off;' >>"$CL_RUN/logs/nginx.out" 2>&1 &
    echo $! >"$CL_RUN/nginx.pid.own"
    cl_wait_health "$CL_PORT" || { echo "cluster: nginx did not come up (see $CL_RUN/logs)" >&2; return 1; }
}

# cl_start: every node, then nginx.
cl_start() {
    _i=1
    while [ "$_i" -le "$CL_N" ]; do
        cl_node_start "$_i" || return 1
        _i=$((_i + 1))
    done
    cl_nginx_start
}

# cl_stop: nginx (QUIT: graceful), then every node (TERM).
cl_stop() {
    _pid=$(cat "$CL_RUN/nginx.pid.own" 2>/dev/null) && { kill -QUIT "$_pid" 2>/dev/null; wait "$_pid" 2>/dev/null; }
    rm -f "$CL_RUN/nginx.pid.own"
    _i=1
    while [ "$_i" -le "$CL_N" ]; do
        cl_node_kill "$_i" TERM
        _i=$((_i + 1))
    done
}

# cl_loaded PORT: the ids of the volumes node PORT has loaded, one a line.
cl_loaded() {
    curl -s --max-time 5 "http://127.0.0.1:$1/api/volumes" |
        grep -o '"id":"[^"]*","source":"[^"]*","loaded":true' | sed 's/^"id":"\([^"]*\)".*/\1/'
}
