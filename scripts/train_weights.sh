#!/usr/bin/env bash
# The exact pipeline that produced policies/weights/*.pt (about 2 hours on 2 CPU cores).
# Each weights file's card (policies/weights/<net>.card.json) records the commands again, with the
# seeds, data size, epochs, the physics check that chose the kept epoch and the image metric.
# Checkpoints and the physics check's trial rows stay in results/train-<net>/ (not in git); a run
# that stops can be continued with the same command plus --resume.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
# Labels widened by the default width tolerance (0.15) and verified in physics: two rehearsed grasps per object.
$PY -m harness dataset generate --set train --scenes 1500 --out data/train-verified --workers 2 --verify
$PY -m harness train --policy affga --data data/train-verified --epochs 5 --out results/train-affga
$PY -m harness train --policy rectangle --data data/train-verified --epochs 12 --precision fp32 --out results/train-rectangle
$PY -m harness train --policy triangle --data data/train-verified --epochs 3 --threads 1 --out results/train-triangle
for net in affga triangle rectangle; do
  cp "results/train-$net/$net.pt" "results/train-$net/$net.card.json" policies/weights/
  cp "results/train-$net/training_curve.png" "policies/weights/$net.training_curve.png"
done
