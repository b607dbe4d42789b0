#!/bin/sh
# seeds.sh FUZZ_DIR - writes the seed corpus to FUZZ_DIR/corpus/<target>/ (nrrd, mhd, nifti,
# dicom, stack, request, config) with the small C generator seedgen.c, built into FUZZ_DIR. Existing corpus
# files (inputs the fuzzer found) are kept; seeds are rewritten.
set -eu
dir=${1:?usage: seeds.sh FUZZ_DIR}
here=$(dirname "$0")
CC=${SEED_CC:-cc}
for t in nrrd mhd nifti dicom stack request config; do mkdir -p "$dir/corpus/$t"; done
mkdir -p "$dir/seeddata"
if [ ! -x "$dir/seedgen" ] || [ "$here/seedgen.c" -nt "$dir/seedgen" ] ||
   [ "$here/../dicom_write.h" -nt "$dir/seedgen" ]; then
    $CC -std=c11 -D_GNU_SOURCE -O1 -Wall -Wextra -I/usr/include/nifti "$here/seedgen.c" \
        -o "$dir/seedgen" -lz -lm
fi
"$dir/seedgen" "$dir/corpus" "$dir/seeddata"
