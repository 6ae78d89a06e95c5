#!/usr/bin/env bash
# Set up the venv (idempotent) and run the main job: the emulated rig experiment with the default
# configuration. Until every brick exists this falls back to the steps that do.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup_env.sh
export MPLBACKEND=Agg
exec .venv/bin/python -m vscl_rig.experiment "$@"
