#!/usr/bin/env bash
# Installs Blender as a Python module (PyPI's `bpy`) into a virtualenv at target/py-bpy, for
# the Blender import test (tests/blender.rs, tests/blender/import_glb.py). Idempotent: quiet and
# fast when bpy already imports there. Exits 0 when `import bpy` works, non-zero with a one-line
# reason otherwise. Needs no root; the shared libraries bpy loads at import time (libX11,
# libXext, libXi, libXfixes, libXrender, libxkbcommon, libSM, libGL) come from Debian
# packages that .ci/run installs when they are missing.
set -uo pipefail
cd "$(dirname "$0")/../.."

# Blender 4.5 LTS, latest patch release: its wheels are built for CPython 3.11 only
# (manylinux_2_28 x86_64, so glibc >= 2.28).
BPY_VERSION=4.5.17
PY=${PYTHON:-python3}
VENV=target/py-bpy

fail() {
  echo "tests/blender/setup.sh: $*" >&2
  exit 1
}

bpy_ok() {
  "$VENV/bin/python" -c "import bpy" >/dev/null 2>&1
}

[ -x "$VENV/bin/python" ] && bpy_ok && exit 0

command -v "$PY" >/dev/null 2>&1 || fail "no $PY on PATH"
pyver=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) || fail "$PY does not run"
[ "$pyver" = 3.11 ] || fail "bpy $BPY_VERSION has wheels for Python 3.11 only, $PY is $pyver"
[ "$(uname -m)" = x86_64 ] || fail "no bpy $BPY_VERSION wheel for $(uname -sm) here (x86_64 Linux only)"

if [ ! -x "$VENV/bin/python" ]; then
  mkdir -p target
  "$PY" -m venv "$VENV" >/dev/null 2>&1 || fail "$PY -m venv $VENV failed (apt-get install python3-venv?)"
fi

log=$VENV/pip-install.log
if ! "$VENV/bin/python" -m pip install --disable-pip-version-check --no-input -q \
  "bpy==$BPY_VERSION" >"$log" 2>&1; then
  reason=$(grep -E '^(ERROR|error):' "$log" | head -1)
  fail "pip install bpy==$BPY_VERSION failed (no network or no wheel?): ${reason:-see $log}"
fi

if ! err=$("$VENV/bin/python" -c "import bpy" 2>&1 >/dev/null); then
  fail "bpy $BPY_VERSION installed but does not import: $(printf '%s\n' "$err" | grep -v '^ ' | tail -1)"
fi
exit 0
