#!/usr/bin/env bash
# A non-editable install works: the wheel into a fresh virtual environment, then the smoke protocol
# run from a folder outside the checkout (the shipped objects, protocols and weights travel with it).
set -euo pipefail
cd "$(dirname "$0")/.."
python=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$python" -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q --disable-pip-version-check -c constraints.txt torch 2>/dev/null || true
"$work/venv/bin/python" -m pip install -q --disable-pip-version-check -c constraints.txt .
cd "$work"
"$work/venv/bin/python" -m harness run --protocol smoke --policy oracle --out "$work/run" > "$work/run.log"
"$work/venv/bin/python" -m harness policies > /dev/null
tail -n 1 "$work/run.log"
test -s "$work/run/summary.csv"
echo "non-editable install: ok"
