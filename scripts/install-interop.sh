#!/usr/bin/env bash
# Install the third-party ground tools the interop (e2e) tests drive, headless, into the venv:
# MAVProxy and MAVSDK.
#
# MAVProxy's declared dependencies pull in GUI/plotting stacks (vtk, opencv-python, matplotlib,
# quantized-mesh-tile: ~850 MB) that a headless `mavproxy.py` never imports. So install MAVProxy itself
# with --no-deps, and first exactly what its headless modules import: pymavlink and numpy (already
# project dependencies), pyserial, defusedxml, pynmeagps. (`pip check` will list the GUI packages as
# missing: expected.)
#
# MAVSDK: the `mavsdk` 4.x wheel is the native binding (ctypes over the bundled C++ libcmavsdk.so; no
# mavsdk_server, no Python dependencies). mavsdk < 4 is the older gRPC wrapper with another API.
#
# Usage: scripts/install-interop.sh [VENV]     (default: .venv in the repository)
# Idempotent: does nothing when the pinned MAVProxy (with its headless dependencies) and MAVSDK are there.
# Without them, tests/e2e/test_mavproxy.py and tests/e2e/test_mavsdk.py skip (saying why).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${1:-.venv}"
PY="$VENV/bin/python"
MAVPROXY_VERSION="1.8.75"
MAVSDK_VERSION="4.1.0"

if [ ! -x "$PY" ]; then
    echo "install-interop: no venv at $VENV (run 'make test' once, or create it first)" >&2
    exit 2
fi
version_of() { "$PY" -c "import importlib.metadata as m; print(m.version('$1'))" 2>/dev/null || true; }
PIP=("$PY" -m pip install -q --disable-pip-version-check)

have="$(version_of MAVProxy)"
if [ "$have" = "$MAVPROXY_VERSION" ] && "$PY" -c 'import serial, defusedxml, pynmeagps' 2>/dev/null; then
    echo "install-interop: MAVProxy $have already installed in $VENV"
else
    "${PIP[@]}" "pymavlink>=2.4.40" "numpy>=1.24" "pyserial>=3.5" "defusedxml>=0.7" "pynmeagps>=1.0"
    "${PIP[@]}" --no-deps "MAVProxy==$MAVPROXY_VERSION"
    "$PY" -c 'import MAVProxy.mavproxy, serial, defusedxml, pynmeagps' >/dev/null
    echo "install-interop: MAVProxy $MAVPROXY_VERSION installed in $VENV (headless, no GUI dependencies)"
fi

have="$(version_of mavsdk)"
if [ "$have" = "$MAVSDK_VERSION" ]; then
    echo "install-interop: MAVSDK $have already installed in $VENV"
else
    "${PIP[@]}" "mavsdk==$MAVSDK_VERSION"
    "$PY" -c 'from mavsdk import Configuration, Mavsdk' >/dev/null       # loads libcmavsdk.so
    echo "install-interop: MAVSDK $MAVSDK_VERSION installed in $VENV (native binding)"
fi
