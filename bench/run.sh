#!/bin/sh
# run.sh BUILD BIN - make bench: the accuracy/speed table (bench/accuracy.c) on the phantoms
# and on every real volume prepared under data/ (make data), the coherent renderer's cost per
# unit of work on the peer benchmark's scenes (bench/cost.c: bench/scenes/*.json and the
# presets' views), then large volumes (bench/large.c: load GB/s and render time from 128^3 to a
# 1 GiB 512x512x2048, made in bench/out/large/ and removed after; served by cohray-server from
# BIN), then cohray-server's latency and throughput under load (bench/latency.c, which starts
# the server from BIN) and the viewer's final frame per preset (bench/final_frame.py), then a
# pool behind nginx (bench/cluster.sh) and cohray-mpi against its rank count (bench/mpi.sh);
# JSON into bench/out/.
BUILD=${1:-build}
BIN=${2:-bin}   # kept before `set --` below clears the arguments
mkdir -p bench/out
set --
for f in data/*.nhdr data/*.nrrd data/*.nii.gz; do [ -f "$f" ] && set -- "$@" "$f"; done
# The presets' views of the real volumes too: what a user of the viewer gets.
for p in ct-head-bone:data/ct-head.nhdr mri-head:data/mri-head.nii.gz \
         ct-head-shaded-bone:data/ct-head.nhdr mri-head-shaded:data/mri-head.nii.gz; do
    [ -f "${p#*:}" ] && set -- "$@" --preset "config/presets/${p%%:*}.json" "${p#*:}"
done
"$BUILD"/bench/accuracy "$@"; rc=$?
# Smooth data under a shaded transfer function that blanks nothing, where coherent's per-cell
# rule gains least on fixed steps (docs/DESIGN.md, "Measured and not kept"): at 256^2 and down
# to step 1/8 only (--quick), as the full table took 7 minutes at 256^2; its own JSON. Not in
# the cost table: one scene of that weight would dominate its fit.
"$BUILD"/bench/accuracy --no-phantoms --quick --size 256 --json bench/out/accuracy-ml-shaded.json \
    --preset bench/ml-shaded.json phantom:ml:128 || rc=1
# Each runs even if one before it fails; any failing fails make bench.
set --
for f in bench/scenes/*.json; do
    v=$(sed -n 's/.*"volume": *"\([^"]*\)".*/\1/p' "$f")
    [ -f "$v" ] && set -- "$@" "$f"
done
for p in ct-head-bone:data/ct-head.nhdr mri-head:data/mri-head.nii.gz \
         ct-head-shaded-bone:data/ct-head.nhdr ct-head-shaded-skin:data/ct-head.nhdr \
         mri-head-shaded:data/mri-head.nii.gz; do
    [ -f "${p#*:}" ] && set -- "$@" --preset "config/presets/${p%%:*}.json" "${p#*:}"
done
# COST_BASELINE=FILE: a cost JSON of another build; each scene's speed-up against it is printed.
[ -n "$COST_BASELINE" ] && set -- --baseline "$COST_BASELINE" "$@"
[ $# -gt 0 ] && { "$BUILD"/bench/cost "$@" || rc=1; }
COHRAY_BIN="$BIN" "$BUILD"/bench/large || rc=1
COHRAY_BIN="$BIN" "$BUILD"/bench/latency || rc=1
# The viewer's final frame per preset (plain Python 3: Debian's, installed when missing).
sh scripts/deps.sh python3 && /usr/bin/python3 bench/final_frame.py --bin "$BIN" || rc=1
# A pool of 3 nodes behind nginx: volume-id hashing against round robin.
sh bench/cluster.sh "$BIN" || rc=1
# Sort-last over MPI: time per frame against the rank count.
sh bench/mpi.sh "$BIN" || rc=1
exit $rc
