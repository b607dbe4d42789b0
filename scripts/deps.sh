#!/bin/sh
# deps.sh - installs the Debian packages cohray needs, only those missing (a no-op when all are
# there). Called by `make deps`, which every target that needs the packages depends on.
set -eu
# libpng-dev and libjpeg-dev write PNG and JPEG in every program; libopenimageio-dev builds the
# image module (EXR, decoding, image stacks), which the programs open only when needed.
# libdcmtk-dev reads DICOM series; chromium and nodejs run the viewer's browser tests
# (tests/test_browser.sh installs playwright-core from npm with its lockfile). The last two are
# data: the CT head (invesalius-examples) and the MRI head (mricron-data) that `make data`
# prepares for the catalog and the real-data tests. nginx balances `make cluster`'s nodes;
# openmpi-bin and libopenmpi-dev build and run cohray-mpi.
PKGS="build-essential pkg-config libmicrohttpd-dev libcjson-dev libpng-dev libjpeg-dev nginx
openmpi-bin libopenmpi-dev
libopenimageio-dev libteem-dev
libnifti2-dev libdcmtk-dev zlib1g-dev curl clang libclang-rt-14-dev chromium nodejs
invesalius-examples mricron-data"
[ $# -gt 0 ] && PKGS="$*"
missing=""
for p in $PKGS; do
    if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
        missing="$missing $p"
    fi
done
# Debian's own nodejs package comes without npm (other builds of nodejs bundle it). Known
# only once nodejs is in, so it is checked before and after the install.
if [ $# -eq 0 ] && command -v node >/dev/null 2>&1 && ! command -v npm >/dev/null 2>&1; then
    missing="$missing npm"
fi
[ -z "$missing" ] && exit 0
echo "deps: installing$missing"
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
# A fresh machine has no package lists yet; a stale list may miss packages: update once.
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends $missing
if [ $# -eq 0 ] && ! command -v npm >/dev/null 2>&1; then
    $SUDO apt-get install -y -qq --no-install-recommends npm
fi
