#!/usr/bin/env bash
# One-command set-up on a fresh Debian/Ubuntu machine (run as root or with sudo available):
# system libraries for off-screen EGL rendering, then the package and its test tools.
set -euo pipefail
cd "$(dirname "$0")/.."

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
if command -v apt-get >/dev/null 2>&1; then
  $SUDO apt-get update -q
  # Mesa EGL (llvmpipe) for pyrender off-screen on a machine with no GPU and no display.
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
    libegl1 libegl-mesa0 libgl1-mesa-dri libgl1 libglib2.0-0
fi

PY=${PYTHON:-python3}
# torch is pinned to a range whose CPU build these machines hold locally (see README).
$PY -m pip install -q -e ".[dev]"
# MAVProxy is only a test peer (a real ground station). --no-deps keeps its GUI extras
# (opencv-python, vtk, wx) out: they would shadow opencv-python-headless.
$PY -m pip install -q --no-deps "MAVProxy==1.8.75"
$PY -m pip install -q pyserial pynmeagps
echo "set-up done: run 'python3 -m pytest'"
