#!/usr/bin/env bash
# Set up dyadbot in a local virtual environment (once) and run the bundled example:
# the bundled two-person conversation → generated motion → both robots in MuJoCo → demo_out/demo.mp4.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
exec .venv/bin/dyadbot demo -o "${1:-demo_out}"
