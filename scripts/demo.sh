#!/usr/bin/env bash
# Set up dyadbot in a local virtual environment (once) and run the bundled example:
# a scripted two-person exchange replayed on both robots in MuJoCo, to demo_out/demo.mp4.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/venv.sh
export MUJOCO_GL="${MUJOCO_GL:-osmesa}"
exec .venv/bin/dyadbot demo -o "${1:-demo_out}"
