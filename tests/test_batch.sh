#!/bin/sh
# test_batch.sh BUILD BIN - cohray-render --batch as a user runs it: several requests in one
# process, a volume shared by two lines loaded once, outputs byte-identical to single runs, bad
# lines reported with their line number and field while the others render (exit 1), blank and
# comment lines skipped, the volume bound (--cache-mib), stdin, and option conflicts.
BIN=${2:-bin}
R="$BIN/cohray-render"
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0; fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAIL: $*"; fi; }
has() { grep -q -- "$2" "$1"; }
# The result line for input line $2 of results file $1.
line() { grep -- "^{\"line\":$2," "$1"; }

A='{"volume": "phantom:tangent:40", "width": 64, "height": 48, "camera": {"azimuth": 30, "elevation": 20}, "materials": [{"range": [30, 100], "color": [0.2, 0.4, 1.0], "extinction": 0.05}, {"range": [100, 255], "color": [1.0, 0.9, 0.6], "opacity": 0.18}]}'
B='{"volume": "phantom:tangent:40", "width": 40, "height": 40, "camera": {"projection": "perspective", "azimuth": -60}, "format": "jpeg", "quality": 85, "materials": [{"range": [100, 255], "color": [1, 1, 1], "opacity": 0.3}]}'
C='{"volume": "phantom:ml:32", "width": 24, "height": 16, "materials": [{"range": [0.5, 1], "color": [1, 0.5, 0], "extinction": 0.2}]}'
cd "$T" || exit 1
case "$R" in /*) ;; *) R="$OLDPWD/$R" ;; esac
for x in A B C; do eval "printf '%s\n' \"\$$x\"" > "$x.json"; done

# Single runs: the reference bytes.
ok "$R" --quiet A.json -o one-a.png > /dev/null
ok "$R" --quiet B.json -o one-b.out > /dev/null
ok "$R" --quiet C.json -o one-c.raw > /dev/null

cat > batch.jsonl <<EOF
# three renders, two of them of one volume, and a bad line of every kind
{"output": "a.png", "request": $A}

{"output": "b.out", "request": $B}
{"output": "bad.png", "request": {"volume": "phantom:tangent:40", "width": 0, "height": 8}}
   # an indented comment
{"request": $C, "output": "c.raw"}
{"output": "junk.png", "request": $A
{"output": "no/such/dir/x.png", "request": $A}
{"output": "nothing.png", "request": {"volume": "no-such-volume.nrrd", "width": 8, "height": 8, "materials": [{"range": [0, 1], "color": [1, 1, 1], "opacity": 0.5}]}}
{"outptu": "typo.png", "request": $A}
{"output": "d.png", "request": $A}
EOF
"$R" --batch batch.jsonl > out.jsonl 2> err.txt
ok test $? -eq 1
# One result line per request line (blank and comment lines give none), in input order.
ok test "$(cut -d, -f1 out.jsonl | tr -d '{"line:' | tr '\n' ' ')" = "2 4 5 7 8 9 10 11 12 "
# The good lines rendered, byte-identical to single runs; the second use of a volume is no load.
ok cmp -s a.png one-a.png
ok cmp -s b.out one-b.out
ok cmp -s c.raw one-c.raw
ok cmp -s d.png one-a.png
line out.jsonl 2 > l2; line out.jsonl 4 > l4; line out.jsonl 7 > l7; line out.jsonl 12 > l12
ok has l2 '"volume_cached":false'
ok has l4 '"volume_cached":true'
ok has l4 '"time_ms":{"queue":0,"load":0,'
ok has l7 '"volume_cached":false'
ok has l7 '"output":"c.raw"'
ok has l12 '"volume_cached":true'
ok has l2 '"rays":3072'
# Each bad line: a JSON error naming the field on stdout, FILE:LINE and the field on stderr.
line out.jsonl 5 > l5; line out.jsonl 8 > l8; line out.jsonl 9 > l9
line out.jsonl 10 > l10; line out.jsonl 11 > l11
ok has l5 '"field":"request.width"'
ok has l5 '"error":"request.width must be'
ok has err.txt 'batch.jsonl:5: request.width must be .*(field request.width)'
ok has l8 '"error":"batch line: invalid JSON'
ok has err.txt 'batch.jsonl:8: batch line: invalid JSON'
ok has l9 '"field":"output"'
ok has err.txt 'batch.jsonl:9: write no/such/dir/x.png: No such file or directory (field output)'
ok has l10 '"field":"request.volume"'
ok has err.txt 'batch.jsonl:10: no-such-volume.nrrd'
ok has l11 '"field":"outptu"'
ok has err.txt 'batch.jsonl:11: outptu: unknown field (did you mean "output"?)'
ok has err.txt 'batch.jsonl: 5 of 9 requests failed'
ok test ! -e bad.png
ok test ! -e nothing.png

# A clean batch from stdin, without outputs (stats only): exit 0, volumes kept across lines.
printf '{"request": %s}\n{"request": %s}\n' "$A" "$A" | "$R" --quiet --batch - > out2.jsonl
ok test $? -eq 0
ok test "$(wc -l < out2.jsonl)" -eq 2
ok has out2.jsonl '"line":2,"output":null,"volume_cached":true'
# --cache-mib 0 keeps nothing between lines: the volume is loaded again, and the image is the same.
printf '{"output": "e1.png", "request": %s}\n{"output": "e2.png", "request": %s}\n' "$A" "$A" \
    > twice.jsonl
# --stats FILE takes the result lines; stdout then stays empty.
ok "$R" --quiet --cache-mib 0 --batch twice.jsonl --stats out3.jsonl > out3.stdout
ok has out3.jsonl '"line":2,"output":"e2.png","volume_cached":false'
ok cmp -s e2.png one-a.png
ok test ! -s out3.stdout
# Options that make no sense with a batch, and a batch file that is not there.
"$R" --batch batch.jsonl -o x.png > /dev/null 2>&1
ok test $? -eq 2
"$R" --batch batch.jsonl A.json > /dev/null 2>&1
ok test $? -eq 2
"$R" --batch no-such.jsonl > /dev/null 2> err4.txt
ok test $? -eq 1
ok has err4.txt 'no-such.jsonl: cannot open'
echo "test_batch.sh: $pass passed, $fail failed"
[ "$fail" -eq 0 ]
