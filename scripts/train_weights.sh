#!/usr/bin/env bash
# The exact pipeline that produced policies/weights/*.pt (about 1 hour on 2 CPU cores).
# Each weights file's card (policies/weights/<net>.card.json) records the commands again, with the
# seeds, data size, epochs and validation metric of the epoch that was kept.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
$PY -m harness dataset generate --set train --scenes 1500 --out data/train --workers 2
# the shipped rectangle weights were trained in fp32, before bf16 autocast existed (its card has no precision field)
$PY -m harness train --policy rectangle --data data/train --epochs 12 --precision fp32 --out results/train-rectangle
$PY -m harness train --policy affga --data data/train --epochs 5 --out results/train-affga
$PY -m harness train --policy triangle --data data/train --epochs 3 --threads 1 --out results/train-triangle
for net in affga triangle rectangle; do
  cp "results/train-$net/$net.pt" "results/train-$net/$net.card.json" "results/train-$net/training_curve.png" policies/weights/
  mv "policies/weights/training_curve.png" "policies/weights/$net.training_curve.png"
done
