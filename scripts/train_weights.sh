#!/usr/bin/env bash
# The exact pipeline that produced policies/weights/*.pt (about 3.5 hours on 2 CPU cores).
# Each weights file's card (policies/weights/<net>.card.json) records the commands again, with the
# seeds, data size, epochs, the physics check that chose the kept epoch and the image metric.
# Checkpoints and the physics check's trial rows stay in results/train-<net>*/ (not in git); a run
# that stops can be continued with the same command plus --resume.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}

# AFFGA-Net (since 2026-12-22): labels within 1.5 cm of a part's centre, the conversion checked at every
# labelled pixel and angle, verified in physics (two rehearsed grasps per object): the labels whose held-out
# precision is 98.8 % (README, "Training data"). They cover about 58 % of the pixels the default labeller
# labels, so the labelled pixels weigh 20 times in the confidence loss, not 10 (at 10 the physics check
# found nothing above 0.5 in 63 of its 80 steps after one epoch). 54 min, then 40 min.
$PY -m harness dataset generate --set train --scenes 1500 --out data/train-ep15 --workers 2 --verify \
  --axis-half-length 0.015 --every-pixel
$PY -m harness train --policy affga --data data/train-ep15 --epochs 5 --lr-halvings 2 --pos-weight 20 \
  --precision fp32 --out results/train-affga-ep15-pw20
# Its width factor (both hands pooled), then its confidence blur per hand, then per hand whether a grasp whose
# descent stops within a depth step of the surface waits for a deeper one (on clutter10 as well, two seeds),
# each chosen in physics on the 'train' objects and written on the card beside the weights (7, 7 and 8 min).
# The other read-out settings (wider, angles, centre) keep their neutral values, which the weights before
# these had chosen too.
W=results/train-affga-ep15-pw20/affga.pt
$PY -m harness calibrate --policy affga --weights $W --gripper all --workers 2 --out results/calibrate-affga-ep15
$PY -m harness calibrate --policy affga --weights $W --gripper all --option blur --per-hand --workers 2 \
  --out results/calibrate-affga-ep15
$PY -m harness calibrate --policy affga --weights $W --gripper all --per-hand --option deeper \
  --protocols single clutter5 clutter10 --seeds 2 --workers 2 --out results/calibrate-affga-ep15-wide
cp $W results/train-affga-ep15-pw20/affga.card.json policies/weights/
cp results/train-affga-ep15-pw20/training_curve.png policies/weights/affga.training_curve.png

# The triangle network and GG-CNN: labels widened by the width tolerance (0.15), checked from both edges of
# each band, across the rim of a hollow part (an upright mug or cup), and verified in physics (two rehearsed
# grasps per object); the epoch kept by the physics check. (The AFFGA-Net weights before 2026-12-22 were
# trained on the same data with the triangle network's recipe; their card is
# results/reference/labels/affga_rims_card.json.)
$PY -m harness dataset generate --set train --scenes 1500 --out data/train-rims --workers 2 --verify

# The triangle network, with the recipe of the AFFGA-Net weights before.
$PY -m harness train --policy triangle --data data/train-rims --epochs 5 --lr-halvings 2 --pos-weight 10 \
  --out results/train-triangle

# GG-CNN, on the same data. A tiny network learns slowly on so few epochs: labelled pixels weighted 20x
# lift its quality map over the 0.5 threshold (at 10x and 10 epochs it stayed just under it: 33.8 %).
# The rectangle weights are trained in fp32.
$PY -m harness train --policy rectangle --data data/train-rims --epochs 12 --lr-halvings 2 --pos-weight 20 \
  --precision fp32 --out results/train-rectangle

for net in triangle rectangle; do
  cp "results/train-$net/$net.pt" "results/train-$net/$net.card.json" policies/weights/
  cp "results/train-$net/training_curve.png" "policies/weights/$net.training_curve.png"
done

# Each network's width factor, chosen in physics on the 'train' objects (never the evaluation seeds)
# among 0.7, 0.85, 1, 1.15, 1.3 and 1.45, and written on its card as "widen" with every factor's figures in
# "widen_calibration", with the hand each is reported with.
$PY -m harness calibrate --policy triangle --gripper three-finger --workers 2 --out results/calibrate-triangle
$PY -m harness calibrate --policy rectangle --gripper parallel --workers 2 --out results/calibrate-rectangle

# Then, with that factor, each network's confidence blur (the Gaussian's standard deviation in pixels
# before the map's pixels are ranked; the released codes use 1, GG-CNN's 2) among 1, 2, 4, 6 and 8, the
# same way, written on its card as "blur" with every value's figures in "blur_calibration".
$PY -m harness calibrate --policy triangle --gripper three-finger --option blur --workers 2 --out results/calibrate-triangle
$PY -m harness calibrate --policy rectangle --gripper parallel --option blur --workers 2 --out results/calibrate-rectangle

# Then, with both, the factor of the wider copy that follows each candidate (1: none), written on the card
# as "wider" with every value's figures in "wider_calibration" (the triangle network's best was the last
# default value, so its range goes on to 2.5).
$PY -m harness calibrate --policy triangle --gripper three-finger --option wider --values 1 1.25 1.5 1.75 2 2.5 \
  --workers 2 --out results/calibrate-triangle
$PY -m harness calibrate --policy rectangle --gripper parallel --option wider --workers 2 --out results/calibrate-rectangle

# Last, with all of these, how many distinct angles are read at each pixel (1: the best bin only), written
# on the card as "angles" with every value's figures in "angles_calibration". GG-CNN has no angle bins.
$PY -m harness calibrate --policy triangle --gripper three-finger --option angles --values 1 2 3 --workers 2 \
  --out results/calibrate-triangle
# And whether each confident region is read from its centre outwards (1) or pixel by pixel (0), written on
# the card as "centre" with its figures in "centre_calibration".
$PY -m harness calibrate --policy rectangle --gripper parallel --option centre --values 0 1 --workers 2 \
  --out results/calibrate-rectangle
$PY -m harness calibrate --policy triangle --gripper three-finger --option centre --values 0 1 --workers 2 \
  --out results/calibrate-triangle
# And whether the harness executes a grasp whose descent something stops within one depth step of the surface
# only where no later candidate comes down deeper (1) or the first that converts (0), written on the card as
# "deeper" with its figures in "deeper_calibration". First chosen on single and clutter5 at seed 101 (2026-12-21,
# at 96e3c41: the AFFGA-Net weights before 1 for the parallel jaw, 0 for three fingers; the triangle network 1; GG-CNN 0); chosen
# again (2026-12-21, at 748943c) on clutter10 as well and at seeds 101 and 102, three times the steps, which the
# cards carry since: those AFFGA-Net weights 0 for the parallel jaw and 1 for three fingers, the others as before. The two
# networks whose angles are bins were measured once more at 2f05fb6, where they read every angle of a step
# in which nothing planned converts (Policy.plan_again): the same choices, whose figures the cards carry.
$PY -m harness calibrate --policy triangle --gripper three-finger --option deeper --protocols single clutter5 clutter10 \
  --seeds 2 --workers 2 --out results/calibrate-triangle-wide4
$PY -m harness calibrate --policy rectangle --gripper parallel --option deeper --protocols single clutter5 clutter10 \
  --seeds 2 --workers 2 --out results/calibrate-rectangle-wide3
