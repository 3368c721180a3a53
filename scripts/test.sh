#!/usr/bin/env bash
# Set up dyadbot with its test tools in a local virtual environment (once) and run the suite.
set -euo pipefail
cd "$(dirname "$0")/.."
DYADBOT_EXTRAS="dev,train,reachy,view" source scripts/venv.sh
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
.venv/bin/ruff check .
exec .venv/bin/python -m pytest -q "$@"
