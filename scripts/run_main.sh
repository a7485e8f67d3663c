#!/usr/bin/env bash
# The main job: sets up .venv/ and runs the paper's studies and the UR5e simulation.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$repo/scripts/setup_venv.sh"
out="${1:-$repo/out}"
cd "$repo"
"$VENV_PY" -m joint_limits_qp reproduce section3 --out "$out/section3"
"$VENV_PY" -m joint_limits_qp reproduce appendix --out "$out/appendix"
"$VENV_PY" -m joint_limits_qp sim pick-and-place --method invariance --out "$out/pick_and_place"
# The bag just recorded, replayed offline with every method.
"$VENV_PY" -m joint_limits_qp replay "$out/pick_and_place/pick_and_place.mcap" --method all \
  --out "$out/replay"
"$VENV_PY" -m joint_limits_qp sim faults --out "$out/faults"
echo
echo "Results are in $out/: section3/ and appendix/ (the paper's studies), pick_and_place/ (the"
echo "UR5e simulation: summary.json, pick_and_place.png, and pick_and_place.mcap, which opens with"
echo "'ros2 bag info' or in Foxglove), replay/ (that bag replayed with every method), faults/."
