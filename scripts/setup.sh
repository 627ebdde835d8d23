#!/usr/bin/env bash
# Installs everything tetpipe needs on a fresh Debian/Ubuntu machine:
# the TetGen program (Debian package `tetgen`) and the Python packages.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}

SUDO=""
if [ "$(id -u)" != "0" ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi

need_apt=()
command -v tetgen >/dev/null 2>&1 || need_apt+=(tetgen)
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
# pyvista/VTK off-screen rendering needs an OpenGL implementation (Mesa's OSMesa/EGL)
[ -e /usr/lib/x86_64-linux-gnu/libOSMesa.so.8 ] || [ -e /usr/lib/aarch64-linux-gnu/libOSMesa.so.8 ] || need_apt+=(libosmesa6 libgl1 libegl1 libxrender1)
if [ ${#need_apt[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1; then
    $SUDO apt-get update -qq || true
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
  else
    echo "setup: please install ${need_apt[*]} with your system's package manager" >&2
  fi
fi
command -v tetgen >/dev/null 2>&1 || { echo "setup: the TetGen program is missing (see README)" >&2; exit 1; }

$PY -m pip install -q --disable-pip-version-check -e ".[all,test]"

# Blender as a module (tetpipe[blender]): bpy 5.0 declares numpy<2 but runs what
# tetpipe uses under numpy 2, so it is installed without its pins (Python 3.11 only).
if $PY -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))'; then
  $PY -c 'import bpy' >/dev/null 2>&1 || \
    $PY -m pip install -q --disable-pip-version-check --no-deps "bpy>=5.0.1,<5.1" zstandard requests
fi
