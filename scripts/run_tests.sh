#!/usr/bin/env bash
# The test suite: sets up .venv/ and runs every test (ruff included), then runs the numpy-only
# tests once more under numpy 1.26 (ROS 2 Jazzy's numpy on Ubuntu 24.04) on Python 3.12.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
source "$repo/scripts/setup_venv.sh"
cd "$repo"
"$VENV_PY" -m pytest -q "$@"

old="$repo/.venv-numpy126"
py312="python3.12"
if ! PYENV_VERSION=3.12.1 "$py312" --version >/dev/null 2>&1; then
  echo "python3.12 not found: running the numpy 1.26 tests with $(python3 --version)"
  py312="python3"
fi
if [ ! -x "$old/bin/python" ]; then
  PYENV_VERSION=3.12.1 "$py312" -m venv "$old"
  "$old/bin/python" -m pip install --quiet --disable-pip-version-check \
    'numpy==1.26.4' 'pytest>=7.4' 'hypothesis>=6.80' 'pyyaml>=6' 2>&1 \
    | { grep -v "^WARNING: Location '.*' is ignored" || true; }
  [ "${PIPESTATUS[0]}" -eq 0 ] || { rm -rf "$old"; exit 1; }
fi
echo "numpy-only tests on $("$old/bin/python" --version), numpy $("$old/bin/python" -c 'import numpy; print(numpy.__version__)'):"
# Only the modules marked numpy_only: the others import pinocchio/proxsuite at collection.
mapfile -t numpy_only < <(grep -l '^pytestmark = pytest.mark.numpy_only' test/test_*.py)
if [ "${#numpy_only[@]}" -eq 0 ]; then
  echo "no numpy_only test modules found" >&2
  exit 1
fi
PYTHONPATH="$repo" "$old/bin/python" -m pytest -q -p no:cacheprovider "${numpy_only[@]}"
