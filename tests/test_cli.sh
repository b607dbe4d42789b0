#!/bin/sh
# test_cli.sh BUILD BIN - cohray-render as a user runs it: renders, writes every format, prints
# stats JSON, gives the same bytes for any thread count, refuses bad input with the field named,
# starts without OpenImageIO (the image module is opened only for EXR and image stacks) and says
# what to do when the module is missing. The batch mode has tests/test_batch.sh.
BIN=${2:-bin}
R="$BIN/cohray-render"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL: $*"; fi; }
has() { grep -q -- "$2" "$1"; }

cat > "$T/req.json" <<'J'
{"volume": "phantom:tangent:40", "width": 64, "height": 48,
 "camera": {"projection": "perspective", "azimuth": 30, "elevation": 20},
 "materials": [{"range": [30, 100], "color": [0.2, 0.4, 1.0], "extinction": 0.05},
               {"range": [100, 255], "color": [1.0, 0.9, 0.6], "opacity": 0.18}]}
J
ok "$R" --quiet "$T/req.json" -o "$T/a.png" > "$T/stats.json"
ok has "$T/stats.json" '"rays":3072'
ok has "$T/stats.json" '"cells":{"blank"'
ok test "$(head -c 4 "$T/a.png" | od -An -c | tr -d ' ')" = "211PNG"
for ext in jpg exr raw; do ok "$R" --quiet "$T/req.json" -o "$T/a.$ext" > /dev/null; done
ok test "$(wc -c < "$T/a.raw")" -eq $((64 * 48 * 16))
# Thread count and tile rows 8 vs 8: bit-identical float output.
ok "$R" --quiet --threads 1 "$T/req.json" -o "$T/t1.raw" > /dev/null
ok "$R" --quiet --threads 2 "$T/req.json" -o "$T/t2.raw" > /dev/null
ok cmp -s "$T/t1.raw" "$T/t2.raw"
# stdin, and the request's format overriding the file name.
sed 's/"width"/"format": "jpeg", "width"/' "$T/req.json" | "$R" --quiet - -o "$T/b.png" > /dev/null
ok test "$(head -c 2 "$T/b.png" | od -An -tx1 | tr -d ' ')" = "ffd8"
# Bad input: exit 1 and a message naming the field.
sed 's/"width": 64/"width": 0/' "$T/req.json" > "$T/bad.json"
"$R" --quiet "$T/bad.json" -o "$T/bad.png" > /dev/null 2> "$T/err.txt"
ok test $? -eq 1
ok has "$T/err.txt" width
sed 's/phantom:tangent:40/phantom:cube/' "$T/req.json" > "$T/bad2.json"
"$R" --quiet "$T/bad2.json" > /dev/null 2> "$T/err2.txt"
ok test $? -eq 1
ok has "$T/err2.txt" phantom
"$R" --bogus > /dev/null 2>&1
ok test $? -eq 2
# Start-up: the dynamic loader's own log (LD_DEBUG=libs) of --help and of a PNG and a JPEG render
# names neither OpenImageIO nor the image module; an EXR render's does (so the check can see it).
LD_DEBUG=libs "$R" --help > /dev/null 2> "$T/ld-help.txt"
ok has "$T/ld-help.txt" 'calling init'
LD_DEBUG=libs "$R" --quiet "$T/req.json" -o "$T/ld.png" > /dev/null 2> "$T/ld-png.txt"
LD_DEBUG=libs "$R" --quiet "$T/req.json" -o "$T/ld.jpg" > /dev/null 2> "$T/ld-jpg.txt"
LD_DEBUG=libs "$R" --quiet "$T/req.json" -o "$T/ld.exr" > /dev/null 2> "$T/ld-exr.txt"
for f in help png jpg; do
    ok test "$(grep -c -e libOpenImageIO -e cohray-image.so "$T/ld-$f.txt")" -eq 0
done
ok has "$T/ld-exr.txt" 'libOpenImageIO'
ok has "$T/ld-exr.txt" 'cohray-image.so'
ok cmp -s "$T/ld.png" "$T/a.png"
# Without the module: PNG still renders; EXR fails with a message naming the file and the fix.
COHRAY_IMAGE_MODULE="$T/none.so" "$R" --quiet "$T/req.json" -o "$T/m.png" > /dev/null
ok test $? -eq 0
COHRAY_IMAGE_MODULE="$T/none.so" "$R" --quiet "$T/req.json" -o "$T/m.exr" > /dev/null \
    2> "$T/err3.txt"
ok test $? -eq 1
ok has "$T/err3.txt" "cannot load the image module (run make, or set COHRAY_IMAGE_MODULE"
ok has "$T/err3.txt" "$T/none.so: cannot open shared object file"
# A volume placed in patient space (NRRD, RAS-stored axes): a named view renders, and the stats
# carry its orientation; the same view of a volume without one is an error naming camera.view.
{ printf 'NRRD0004\ntype: uint8\ndimension: 3\nsizes: 8 8 8\nspace: right-anterior-superior\n'
  printf 'space directions: (1,0,0) (0,1,0) (0,0,2)\nspace origin: (0,0,0)\nencoding: raw\n\n'
  head -c 512 /dev/urandom; } > "$T/placed.nrrd"
printf '{"volume": "%s", "width": 16, "height": 16, "camera": {"view": "%s"},
 "materials": [{"range": [100, 255], "color": [1, 1, 1], "extinction": 0.1}]}\n' \
    "$T/placed.nrrd" superior > "$T/view.json"
ok "$R" --quiet "$T/view.json" -o "$T/view.png" > "$T/view-stats.json"
ok has "$T/view-stats.json" '"axes":"RAS"'
ok grep -qF '"index_to_world":[[-1,0,0,0],[0,-1,0,0],[0,0,2,0],[0,0,0,1]]' "$T/view-stats.json"
sed "s|$T/placed.nrrd|phantom:ml:16|" "$T/view.json" > "$T/view-plain.json"
"$R" --quiet "$T/view-plain.json" -o "$T/view2.png" > /dev/null 2> "$T/view-err.txt"
ok test $? -eq 1
ok has "$T/view-err.txt" 'camera.view "superior" needs a volume with a patient orientation'
# A viewer preset (a "name", no size) with a volume id from --data-dir: the id is the file's name
# without its extension, as the server names it; the image equals the request with the path.
mkdir "$T/data"
cp "$T/placed.nrrd" "$T/data/head.nrrd"
printf '{"name": "A head", "volume": "head", "camera": {"azimuth": 30},
 "materials": [{"range": [100, 255], "color": [1, 0.8, 0.6], "extinction": 0.2}]}\n' > "$T/p.json"
ok "$R" --quiet --data-dir "$T/data" --size 24x20 --preset "$T/p.json" -o "$T/p.raw" > "$T/p-st.json"
ok has "$T/p-st.json" '"width":24,"height":20'
printf '{"volume": "%s", "width": 24, "height": 20, "camera": {"azimuth": 30},
 "materials": [{"range": [100, 255], "color": [1, 0.8, 0.6], "extinction": 0.2}]}\n' \
    "$T/data/head.nrrd" > "$T/p-path.json"
ok "$R" --quiet "$T/p-path.json" -o "$T/p-path.raw" > /dev/null
ok cmp -s "$T/p.raw" "$T/p-path.raw"
# --size over a request's own size; a preset without a size, an unknown id, an id without
# --data-dir, a "name" in a plain request and a bad --size are errors that say what to give.
ok "$R" --quiet --size 8x6 "$T/p-path.json" -o "$T/s.raw" > /dev/null
ok test "$(wc -c < "$T/s.raw")" -eq $((8 * 6 * 16))
"$R" --quiet --data-dir "$T/data" --preset "$T/p.json" > /dev/null 2> "$T/e1.txt"
ok test $? -eq 1
ok has "$T/e1.txt" 'width is required (or give --size WxH)'
printf '{"name": "x", "volume": "phantom:ml:16"}\n' > "$T/p-nomat.json"
"$R" --quiet --preset "$T/p-nomat.json" > /dev/null 2> "$T/e1b.txt"
ok test $? -eq 1
ok has "$T/e1b.txt" 'width is required (or give --size WxH)'
"$R" --quiet --size 8x8 --preset "$T/p-nomat.json" > /dev/null 2> "$T/e1c.txt"
ok has "$T/e1c.txt" 'materials is required'
ok test "$(grep -c -- '--size' "$T/e1c.txt")" -eq 0
sed 's/"head"/"hed"/' "$T/p.json" > "$T/p-bad.json"
"$R" --quiet --data-dir "$T/data" --size 8x8 --preset "$T/p-bad.json" > /dev/null 2> "$T/e2.txt"
ok test $? -eq 1
ok has "$T/e2.txt" "hed: no such file, and no volume of $T/data has that id"
"$R" --quiet --size 8x8 --preset "$T/p.json" > /dev/null 2> "$T/e3.txt"
ok test $? -eq 1
ok has "$T/e3.txt" 'head: no such file (a volume id? --data-dir DIR finds those)'
"$R" --quiet --data-dir "$T/data" --size 8x8 "$T/p.json" > /dev/null 2> "$T/e4.txt"
ok test $? -eq 1
ok has "$T/e4.txt" 'name: unknown field'
"$R" --quiet --data-dir "$T/nodir" --size 8x8 --preset "$T/p.json" > /dev/null 2> "$T/e5.txt"
ok test $? -eq 2
ok has "$T/e5.txt" "nodir: not a directory"
# With --data-dir a phantom and a spec that is no id reach the loader; a missing file's name
# (ids may hold dots) is said to be neither.
sed 's|"head"|"phantom:ml:16"|' "$T/p.json" > "$T/p-ph.json"
ok "$R" --quiet --data-dir "$T/data" --size 8x8 --preset "$T/p-ph.json" > /dev/null
sed 's|"head"|"gone.nrrd"|' "$T/p.json" > "$T/p-gone.json"
"$R" --quiet --data-dir "$T/data" --size 8x8 --preset "$T/p-gone.json" > /dev/null 2> "$T/e6.txt"
ok test $? -eq 1
ok has "$T/e6.txt" "gone.nrrd: no such file, and no volume of $T/data has that id"
sed "s|\"head\"|\"$T/data#series=3\"|" "$T/p.json" > "$T/p-series.json"
"$R" --quiet --data-dir "$T/data" --size 8x8 --preset "$T/p-series.json" > /dev/null 2> "$T/e7.txt"
ok test $? -eq 1
ok test "$(grep -c 'has that id' "$T/e7.txt")" -eq 0
for s in 8 x8 8x 0x8 8x8x8 9000x8; do
    "$R" --quiet --size "$s" --preset "$T/p.json" > /dev/null 2>&1
    ok test $? -eq 2
done
"$R" --quiet --size 8x8 --preset "$T/p.json" "$T/p-path.json" > /dev/null 2>&1
ok test $? -eq 2
# Batch lines take ids from --data-dir too; a line with an unknown id fails alone.
printf '{"output": "%s", "request": %s}\n{"request": %s}\n' "$T/b1.raw" \
    "$(sed 's/"name": "A head", //; s/"camera"/"width": 24, "height": 20, "camera"/' "$T/p.json" |
       tr -d '\n')" \
    "$(sed 's/"name": "A head", //; s/"camera"/"width": 8, "height": 8, "camera"/' "$T/p-bad.json" |
       tr -d '\n')" > "$T/b.jsonl"
"$R" --quiet --data-dir "$T/data" --batch "$T/b.jsonl" > "$T/b-res.txt" 2> /dev/null
ok test $? -eq 1
ok cmp -s "$T/b1.raw" "$T/p-path.raw"
ok grep -q '"line":2,.*"field":"request.volume"' "$T/b-res.txt"
echo "test_cli.sh: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
