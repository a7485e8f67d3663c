#!/usr/bin/env bash
# The main job: sets up .venv/ and runs the paper's studies and the UR5e simulation.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$repo/scripts/setup_venv.sh"
out="${1:-$repo/out}"
cd "$repo"
"$VENV_PY" -m joint_limits_qp reproduce section3 --out "$out/section3"
"$VENV_PY" -m joint_limits_qp reproduce appendix --out "$out/appendix"
if "$VENV_PY" -m joint_limits_qp sim pick-and-place --help >/dev/null 2>&1; then
  "$VENV_PY" -m joint_limits_qp sim pick-and-place --method invariance --out "$out/pick_and_place"
fi
echo
echo "Results are in $out/ (JSON summaries and PNG figures; the bag opens with"
echo "'ros2 bag info $out/pick_and_place/pick_and_place.mcap' or in Foxglove)."
