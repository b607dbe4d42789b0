#!/bin/sh
# peer.sh BIN [peer.py options] - make bench-peer: cohray against VTK's CPU ray caster
# (bench/peer.py). Installs what only this benchmark needs (VTK's Python module, numpy, Xvfb and
# xauth for xvfb-run) through scripts/deps.sh, then runs the driver in a private X server:
# Debian's VTK draws even its CPU mapper's image through OpenGL and has no headless (OSMesa/EGL)
# build, so it renders off-screen into a virtual display that xvfb-run starts and stops.
set -eu
cd "$(dirname "$0")/.."   # the repository root: scenes, data/ and BIN are relative to it
BIN=${1:-bin}
[ $# -gt 0 ] && shift
sh scripts/deps.sh python3-vtk9 python3-numpy xvfb xauth
mkdir -p bench/out
# Debian's interpreter by its path: a python3 earlier in PATH may not see the vtk module.
exec xvfb-run -a -s "-screen 0 2048x2048x24 -nolisten tcp" \
    /usr/bin/python3 bench/peer.py --bin "$BIN" "$@"
