#!/usr/bin/env bash
# Sets up tetpipe on a fresh machine, in the checkout's own environment `.venv`:
#   1. system packages through apt where it exists: the TetGen program (Debian `tetgen`),
#      Mesa for off-screen pictures, Chromium for the report test, dolfinx for the interop
#      test, the venv module;
#   2. `.venv` made with the Python it finds ($PY, else python3), after checking its version;
#   3. every Python package at the exact version of `requirements.lock` (uv pip sync: what
#      the lock does not name is removed, so a package missing from it fails the tests),
#      then tetpipe itself, editable, without resolving anything again.
# Nothing is installed into the system's or the user's site-packages.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
VENV=${VENV:-.venv}
LOCK=requirements.lock

say() { echo "setup: $*" >&2; }

# --- the Python -------------------------------------------------------------------
command -v "$PY" >/dev/null 2>&1 || { say "no Python found as '$PY'; install Python 3.11 (3.12 and 3.13 work without Blender) and run again, or set PY=/path/to/python3.11"; exit 1; }
ver=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) || { say "'$PY' is on PATH but does not run (a pyenv shim of a version not selected?); set PY=/path/to/python3.11"; exit 1; }
case "$ver" in
  3.11) ;;
  3.12|3.13) say "Python $ver: supported, but Blender's bpy wheel exists for 3.11 only, so tetpipe.blender and its tests are skipped (PY=python3.11 for them)" ;;
  *) say "Python $ver ($("$PY" -c 'import sys; print(sys.executable)')) is not supported: tetpipe needs 3.11, 3.12 or 3.13 (3.11 where Blender's bpy is wanted). Set PY=/path/to/python3.11 and run again."; exit 1 ;;
esac

# --- system packages ----------------------------------------------------------------
SUDO=""
if [ "$(id -u)" != "0" ] && command -v sudo >/dev/null 2>&1; then SUDO="sudo"; fi
need_apt=()
command -v tetgen >/dev/null 2>&1 || need_apt+=(tetgen)
command -v chromium >/dev/null 2>&1 || need_apt+=(chromium)
# pyvista/VTK off-screen rendering needs an OpenGL implementation (Mesa's OSMesa/EGL)
[ -e /usr/lib/x86_64-linux-gnu/libOSMesa.so.8 ] || [ -e /usr/lib/aarch64-linux-gnu/libOSMesa.so.8 ] || need_apt+=(libosmesa6 libgl1 libegl1 libxrender1)
# dolfinx (Debian's python3-dolfinx, for /usr/bin/python3, with mpirun) reads tetpipe's .xdmf in
# tests/test_dolfinx.py; about 1 GB; SKIP_DOLFINX=1 leaves it out (those tests then skip, saying why)
if [ -z "${SKIP_DOLFINX:-}" ] && ! { [ -x /usr/bin/python3 ] && /usr/bin/python3 -c 'import dolfinx' >/dev/null 2>&1 && command -v mpirun >/dev/null 2>&1; }; then
  need_apt+=(python3-dolfinx openmpi-bin)
fi
# Debian's Python has venv and ensurepip in packages of their own
"$PY" -c 'import ensurepip, venv' >/dev/null 2>&1 || need_apt+=("python$ver-venv")
if [ ${#need_apt[@]} -gt 0 ]; then
  if command -v apt-get >/dev/null 2>&1; then
    say "apt-get install ${need_apt[*]}"
    $SUDO apt-get update -qq || true
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
  else
    say "please install ${need_apt[*]} with your system's package manager (see the README's 'Elsewhere')"
  fi
fi
command -v tetgen >/dev/null 2>&1 || [ -n "${TETPIPE_TETGEN:-}" ] || { say "the TetGen program is missing: install it (Debian/Ubuntu: apt-get install tetgen) or point \$TETPIPE_TETGEN at it (see the README)"; exit 1; }

# --- the environment ----------------------------------------------------------------
# a .venv made by another Python (another version, or a Python that is gone) is made anew
if [ -x "$VENV/bin/python" ] && [ "$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null)" != "$ver" ]; then
  say "$VENV was made with another Python; making it again with $PY ($ver)"
  rm -rf "$VENV"
fi
[ -x "$VENV/bin/python" ] || { say "creating $VENV with $PY ($ver)"; "$PY" -m venv "$VENV"; }

# uv, at the version the lock names, installs the lock (pip would do it too, only slower)
uv_ver=$(sed -n 's/^uv==\([^ ;]*\).*/\1/p' "$LOCK")
[ -n "$uv_ver" ] || { say "$LOCK names no uv version"; exit 1; }
if [ "$("$VENV/bin/uv" --version 2>/dev/null | cut -d' ' -f2)" != "$uv_ver" ]; then
  "$VENV/bin/python" -m pip install -q --disable-pip-version-check "uv==$uv_ver"
fi
UV=("$VENV/bin/uv" pip)
# --compile-bytecode: the .pyc files are written now, once.  uv leaves them out by default, and
# where PYTHONDONTWRITEBYTECODE is set Python never writes them either, so every process (each
# CLI call, each isolated backend run, each test child) compiled numpy, matplotlib, pyvista ...
# from source again: 1-4 s per start on a small machine.
"${UV[@]}" sync -q --python "$VENV/bin/python" --require-hashes --compile-bytecode "$LOCK"
"${UV[@]}" install -q --python "$VENV/bin/python" --no-deps --no-build-isolation -e .
# tetpipe's own modules too (a module edited later is compiled again where it is stale: always correct)
"$VENV/bin/python" -m compileall -q tetpipe >/dev/null || say "could not byte-compile tetpipe (it runs anyway)"
"$VENV/bin/python" -c 'import tetpipe' || { say "tetpipe does not import in $VENV"; exit 1; }
say "ready: $VENV ($("$VENV/bin/python" -c 'import sys; print(sys.version.split()[0])')), $(grep -c '^[a-z]' "$LOCK") locked packages; try $VENV/bin/tetpipe --help"
