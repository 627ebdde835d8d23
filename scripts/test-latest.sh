#!/usr/bin/env bash
# make test-latest: the test suite on the newest release of every dependency, in a scratch
# environment (.venv-latest), with the version ranges of setup.cfg lifted, so that what the
# next releases break shows here before a user meets it. The lock and .venv are untouched.
# Prints the packages whose newest release differs from the lock, then runs the suite
# (extra pytest arguments: make test-latest ARGS="-x tests/test_geometry.py").
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-python3}
VENV=${VENV_LATEST:-.venv-latest}
UV=.venv/bin/uv
[ -x "$UV" ] || { echo "test-latest: run 'make setup' first (it brings uv)" >&2; exit 1; }

overrides=$(mktemp)
trap 'rm -f "$overrides"' EXIT
# every requirement named in setup.cfg, without its range (its environment marker kept);
# numpy also loses bpy's numpy<2 pin, as in the lock
.venv/bin/python - "$overrides" <<'EOF'
import configparser, re, sys
cfg = configparser.ConfigParser()
cfg.read("setup.cfg")
lines = cfg["options"]["install_requires"].splitlines()
for extra in cfg["options.extras_require"].values():
    lines += extra.splitlines()
out = {}
for line in filter(None, (x.strip() for x in lines)):
    req, _, marker = line.partition(";")
    name = re.match(r"[A-Za-z0-9_.\-]+(\[[^\]]*\])?", req.strip()).group(0)
    out[name] = f"{name} ; {marker.strip()}" if marker.strip() else name
open(sys.argv[1], "w").write("\n".join(sorted(out.values())) + "\n")
EOF

rm -rf "$VENV"
"$UV" venv -q --python "$PY" "$VENV"
"$UV" pip install -q --python "$VENV/bin/python" --refresh --override "$overrides" -e ".[all,test,blender,dev]"

echo "test-latest: newest releases that differ from requirements.lock:"
"$UV" pip freeze --python "$VENV/bin/python" --exclude-editable | while IFS='=' read -r name _ ver; do
  locked=$(grep -iE "^${name//[-_.]/[-_.]}==" requirements.lock | head -n 1 | sed 's/^[^=]*==\([^ ;]*\).*/\1/')
  [ "$locked" = "$ver" ] || echo "  $name $ver (lock: ${locked:-not locked})"
done
"$VENV/bin/python" -m pytest -q -p no:cacheprovider ${ARGS:-}
