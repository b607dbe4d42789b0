#!/bin/sh
# prepare-data.sh [DIR] - real volumes from Debian packages into DIR (default data/, not in git).
# The MRI head of mricron-data (ch2.nii.gz, 181x217x181 u8, 1 mm) is copied as mri-head.nii.gz
# (a copy, not a link: the server's catalog refuses links that lead out of its data directory).
# The CT head of invesalius-examples: Cranium.inv3 is a gzip tar holding main.plist (shape,
# spacing, dtype) and matrix.dat (raw int16 little-endian samples in Hounsfield units, x
# fastest). It is unpacked once and described by a detached NRRD header (ct-head.nhdr) that
# teem reads. Idempotent: does nothing when the header is already there. Every file is written
# under a hidden temporary name in DIR and renamed into place once whole, so a disk that fills up
# (or a write that fails) leaves no partial file for the next run to take as done.
set -eu
DIR=${1:-data}
INV=/usr/share/doc/invesalius-examples/examples/Cranium.inv3
MRI=/usr/share/mricron/templates/ch2.nii.gz
mkdir -p "$DIR"
sh "$(dirname "$0")/deps.sh" invesalius-examples mricron-data
# put SRC NAME: copies SRC into DIR/NAME through a temporary file (removed if the copy fails).
put() {
    cp "$1" "$DIR/.$2.tmp" || { rm -f "$DIR/.$2.tmp"; echo "prepare-data: cannot write $DIR/$2" >&2; exit 1; }
    mv "$DIR/.$2.tmp" "$DIR/$2"
}
if [ ! -f "$DIR/mri-head.nii.gz" ]; then
    put "$MRI" mri-head.nii.gz
    echo "prepare-data: wrote $DIR/mri-head.nii.gz (from mricron-data)"
fi
[ -f "$DIR/ct-head.nhdr" ] && [ -f "$DIR/ct-head.raw" ] && exit 0
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
tar -xzf "$INV" -C "$T"
plist=$(find "$T" -name main.plist | head -n 1)
matrix=$(dirname "$plist")/matrix.dat
[ -f "$plist" ] && [ -f "$matrix" ] || { echo "prepare-data: $INV: no main.plist/matrix.dat" >&2; exit 1; }
# The plist lists shape as z, y, x (numpy order) and spacing as x, y, z.
flat=$(tr -d ' \t\n\r' < "$plist")
field() { # the numbers of the array after <key>$1</key>, space-separated
    printf '%s' "$flat" | sed "s/.*<key>$1<\\/key><array>//; s/<\\/array>.*//; s/<[^>]*>/ /g"
}
shape=$(field shape)
spacing=$(field spacing)
dtype=$(printf '%s' "$flat" | grep -o '<key>dtype</key><string>[a-z0-9]*' | sed 's/.*>//')
set -- $shape
nz=$1; ny=$2; nx=$3
set -- $spacing
sx=$1; sy=$2; sz=$3
[ "$dtype" = int16 ] || { echo "prepare-data: unexpected dtype '$dtype'" >&2; exit 1; }
bytes=$(wc -c < "$matrix")
[ "$bytes" -eq $((nx * ny * nz * 2)) ] || { echo "prepare-data: matrix.dat has $bytes bytes, want $((nx * ny * nz * 2))" >&2; exit 1; }
put "$matrix" ct-head.raw
cat > "$T/ct-head.nhdr" <<H
NRRD0004
# CT head from Debian's invesalius-examples (Cranium.inv3), Hounsfield units
type: int16
dimension: 3
sizes: $nx $ny $nz
spacings: $sx $sy $sz
endian: little
encoding: raw
data file: ct-head.raw
H
put "$T/ct-head.nhdr" ct-head.nhdr
echo "prepare-data: wrote $DIR/ct-head.nhdr ($nx x $ny x $nz int16, spacing $sx $sy $sz)"
