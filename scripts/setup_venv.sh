#!/usr/bin/env bash
# Creates the virtual environment at .venv/ (when missing) and installs the package with its
# PyPI dependencies into it; reuses it, and skips pip, when the requirements did not change.
# Usage: source scripts/setup_venv.sh   (sets VENV_PY to the environment's python)
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$repo/.venv"
python="${PYTHON:-python3}"
if [ -x "$venv/bin/python" ] && ! "$venv/bin/python" -m pip --version >/dev/null 2>&1; then
  # An interrupted first run leaves an environment without pip: start it again.
  echo "$venv has no pip (an interrupted set-up?): creating it again"
  rm -rf "$venv"
fi
if [ ! -x "$venv/bin/python" ]; then
  echo "Creating $venv with $($python --version 2>&1)"
  "$python" -m venv "$venv"
fi
stamp="$venv/.requirements.sha256"
want="$(cat "$repo/requirements.txt" "$repo/requirements-test.txt" "$repo/setup.py" | sha256sum | cut -d' ' -f1)"
pip_install() {
  # Some machines list local package folders that do not exist; pip warns once per package.
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check "$@" 2>&1 \
    | { grep -v "^WARNING: Location '.*' is ignored" || true; }
  return "${PIPESTATUS[0]}"
}
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "Installing dependencies into $venv (requirements-test.txt)"
  pip_install -r "$repo/requirements-test.txt"
  pip_install --no-deps -e "$repo"
  echo "$want" > "$stamp"
fi
VENV_PY="$venv/bin/python"
export VENV_PY
