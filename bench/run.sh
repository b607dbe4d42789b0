#!/bin/sh
# run.sh BUILD BIN - make bench: the accuracy/speed table (bench/accuracy.c) on the phantoms
# and on every real volume prepared under data/ (make data), JSON into bench/out/.
BUILD=${1:-build}
mkdir -p bench/out
set --
for f in data/*.nhdr data/*.nrrd; do [ -f "$f" ] && set -- "$@" "$f"; done
"$BUILD"/bench/accuracy "$@"
