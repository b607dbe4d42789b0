#!/bin/sh
# mpi.sh BIN - cohray-mpi's time per frame against the rank count (make bench-mpi, and make
# bench): the same request on 1, 2 and 4 ranks (4 oversubscribed on a 2-core machine), each the
# median of 7 frames after the load; per row the frame time, the slowest rank's render, the wait
# for the slowest part, the compositing after it (direct send, combine, gather) and its share of
# the frame, and the frame time of 1 rank over this one. Figures, not assertions.
BIN=${1:-bin}
root=""; [ "$(id -u)" -eq 0 ] && root="--allow-run-as-root"
out=$(mktemp -d /tmp/cohray-bench-mpi-XXXXXX)
run() { # NAME REQUEST
    printf '%s\n' "$2" >"$out/req.json"
    echo "cohray-mpi, $1:"
    printf '  %5s %10s %10s %8s %12s %7s %8s\n' ranks frame_ms render_ms wait_ms composite_ms share speedup
    base=""
    for np in 1 2 4; do
        line=$(timeout 300 mpirun $root --oversubscribe --mca mpi_yield_when_idle 1 -np "$np" \
            "$BIN/cohray-mpi" --repeat 7 "$out/req.json" -o "$out/img.png" 2>"$out/err") ||
            { echo "  $np ranks failed: $(tail -n 3 "$out/err")"; continue; }
        get() { printf '%s' "$line" | sed -n "s/.*\"$1\": \([0-9.]*\).*/\1/p"; }
        f=$(get frame_ms); [ -z "$base" ] && base=$f
        printf '  %5d %10s %10s %8s %12s %7s %7.2fx\n' "$np" "$f" "$(get render_ms)" "$(get wait_ms)" \
            "$(get composite_ms)" "$(get composite_share)" "$(echo "$base $f" | awk '{ print $1 / $2 }')"
    done
}
M='"materials": [{"range": [0.2, 0.6], "color": [1, 0.5, 0.2], "opacity": 0.1}, {"range": [0.6, 1], "color": [0.3, 0.6, 1], "opacity": 0.4}]'
run "phantom:ml:128 384x384 composite" "{\"volume\": \"phantom:ml:128\", \"width\": 384, \"height\": 384, \"camera\": {\"azimuth\": 30, \"elevation\": 20}, $M}"
run "phantom:ml:128 384x384 MIP" "{\"volume\": \"phantom:ml:128\", \"width\": 384, \"height\": 384, \"mode\": \"mip\", \"camera\": {\"azimuth\": 30, \"elevation\": 20}, $M}"
if [ -f data/ct-head.nhdr ]; then
    run "ct-head 384x384 composite (preset ct-head-bone's view and materials)" \
        "$(sed -e 's/"name": *"[^"]*", *//' -e 's|"volume": *"[^"]*"|"volume": "data/ct-head.nhdr", "width": 384, "height": 384|' config/presets/ct-head-bone.json)"
fi
rm -rf "$out"
