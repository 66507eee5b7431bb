#!/usr/bin/env bash
# Creates .venv in the repository and installs the harness (editable) with its test tools.
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { echo "error: Python 3.11 or newer is needed" >&2; exit 1; }
[ -x .venv/bin/python ] || "$python" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip
# Prefer the light CPU build of torch where this machine has it on disk; elsewhere pip picks its usual build.
.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt torch 2>/dev/null || true
.venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[dev,ray]"
echo "installed into $(pwd)/.venv"
