#!/usr/bin/env bash
# The exact pipeline that produced policies/weights/*.pt (about 1.5 hours on 2 CPU cores).
# Each weights file's card (policies/weights/<net>.card.json) records the commands again, with the
# seeds, data size, epochs, the physics check that chose the kept epoch and the image metric.
# Checkpoints and the physics check's trial rows stay in results/train-<net>/ (not in git); a run
# that stops can be continued with the same command plus --resume.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}

# AFFGA-Net: labels widened by the width tolerance (0.15), checked from both edges of each band and
# verified in physics (two rehearsed grasps per object); the epoch kept by the physics check.
$PY -m harness dataset generate --set train --scenes 1500 --out data/train-verified --workers 2 --verify
$PY -m harness train --policy affga --data data/train-verified --epochs 5 --lr-halvings 2 --pos-weight 10 \
  --out results/train-affga

# The triangle network, on the same data and recipe as AFFGA-Net.
$PY -m harness train --policy triangle --data data/train-verified --epochs 5 --lr-halvings 2 --pos-weight 10 \
  --out results/train-triangle

# GG-CNN, on the same data. A tiny network learns slowly on so few epochs: labelled pixels weighted 20x
# lift its quality map over the 0.5 threshold (at 10x and 10 epochs it stayed just under it: 33.8 %).
# The rectangle weights are trained in fp32.
$PY -m harness train --policy rectangle --data data/train-verified --epochs 12 --lr-halvings 2 --pos-weight 20 \
  --precision fp32 --out results/train-rectangle

for net in affga triangle rectangle; do
  cp "results/train-$net/$net.pt" "results/train-$net/$net.card.json" policies/weights/
  cp "results/train-$net/training_curve.png" "policies/weights/$net.training_curve.png"
done

# The triangle network predicts widths too narrow (a jaw lands on the object and eq. 11 refuses it):
# its card's "widen" (1.3) was chosen among 1.0, 1.15, 1.3 and 1.45 by these runs on the 'train'
# objects, never the evaluation seeds; its widen_calibration holds their rates. Add "widen" to the
# copied card by hand once chosen. AFFGA-Net and GG-CNN lost rate when widened and keep 1.
for widen in 1.0 1.15 1.3 1.45; do
  for protocol in single clutter5; do
    $PY -m harness run --protocol $protocol --policy triangle --gripper three-finger --objects train --seed 101 \
      --override successes_per_object=3 --override max_attempts=150 --override max_attempts_per_object=10 \
      --policy-option widen=$widen --out "results/widen-triangle-$widen-$protocol"
  done
done
