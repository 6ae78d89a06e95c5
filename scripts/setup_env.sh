#!/usr/bin/env bash
# Create (or reuse) the project venv in .venv with Python 3.11 and install vscl_rig into it.
# Idempotent: a second run reuses the venv and only re-installs when requirements or setup.py changed.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
if ! command -v "$PY" >/dev/null 2>&1; then
  echo "error: $PY not found; vscl_rig needs Python 3.11 (the ROS 2 Jazzy wheels are cp311)" >&2
  exit 2
fi
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $PY"
  "$PY" -m venv .venv
fi
stamp=.venv/.vscl_rig_stamp
want=$(cat requirements.txt setup.py setup.cfg package.xml | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing dependencies (about 30 s on a fresh machine)"
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q -e . --no-deps
  echo "$want" > "$stamp"
else
  echo "[setup] .venv is up to date"
fi
