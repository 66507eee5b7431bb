#!/usr/bin/env bash
# The exact pipeline that produced policies/weights/*.pt (about 4 hours on 2 CPU cores).
# Each weights file's card (policies/weights/<net>.card.json) records the commands again, with the
# seeds, data size, epochs, the physics check that chose the kept epoch and the image metric.
# Checkpoints, every epoch's weights (epochs/) and the physics check's trial rows stay in results/train-<net>*/
# (not in git); a run that stops can be continued with the same command plus --resume.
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
# deeper over 0, 1 and 10 depth steps since 2026-12-25, at 0e83eba, where a stop by the floor stopped
# counting as shallow (8 min; the card's figures; it chose 1 for both hands, where 0 and 1 alone at
# 4efff45 had chosen 1 for the parallel jaw and 0 for three fingers).
$PY -m harness calibrate --policy affga --weights $W --gripper all --per-hand --option deeper --values 0 1 10 \
  --protocols single clutter5 clutter10 --seeds 2 --workers 2 --out results/calibrate-affga-deeper10
cp $W results/train-affga-ep15-pw20/affga.card.json policies/weights/
cp results/train-affga-ep15-pw20/training_curve.png policies/weights/affga.training_curve.png

# The triangle network (since 2026-12-22), on the same data with AFFGA-Net's recipe (pos-weight 20), in
# bfloat16 as the weights before it were (27 min on this CPU, which has AVX-512 BF16; emulated elsewhere, and
# several times slower). Then each read-out setting in physics on the 'train' objects, in the order below,
# each with the ones chosen before it (4, 3, 4, 2, 1 and 3 min): every one kept its neutral value but `deeper`.
T=results/train-triangle-ep15/triangle.pt
$PY -m harness train --policy triangle --data data/train-ep15 --epochs 5 --lr-halvings 2 --pos-weight 20 \
  --precision bf16 --out results/train-triangle-ep15
$PY -m harness calibrate --policy triangle --weights $T --gripper three-finger --workers 2 --out results/calibrate-triangle-ep15
for option in blur "wider --values 1 1.25 1.5 1.75 2 2.5" "angles --values 1 2 3" "centre --values 0 1"; do
  # shellcheck disable=SC2086  # the option's name and its values, split on purpose
  $PY -m harness calibrate --policy triangle --weights $T --gripper three-finger --option $option --workers 2 \
    --out results/calibrate-triangle-ep15
done
# deeper over 0, 1 and 10 since 2026-12-25, at 0e99363 (4 min; chose 1, as 0 and 1 alone had).
$PY -m harness calibrate --policy triangle --weights $T --gripper three-finger --per-hand --option deeper \
  --values 0 1 10 --protocols single clutter5 clutter10 --seeds 2 --workers 2 --out results/calibrate-triangle-deeper10
cp $T results/train-triangle-ep15/triangle.card.json policies/weights/
cp results/train-triangle-ep15/training_curve.png policies/weights/triangle.training_curve.png

# GG-CNN: labels widened by the width tolerance (0.15), checked from both edges of each band, across the rim
# of a hollow part (an upright mug or cup), and verified in physics (two rehearsed grasps per object); the
# epoch kept by the physics check. (The AFFGA-Net and triangle weights before 2026-12-22 were trained on the
# same data, with --pos-weight 10; their cards are results/reference/labels/{affga,triangle}_rims_card.json.
# GG-CNN trained on data/train-ep15 did worse, at pos-weight 40 and 20: rectangle_every_pixel_pw*_card.json.)
$PY -m harness dataset generate --set train --scenes 1500 --out data/train-rims --workers 2 --verify

# GG-CNN. A tiny network learns slowly on so few epochs: labelled pixels weighted 20x
# lift its quality map over the 0.5 threshold (at 10x and 10 epochs it stayed just under it: 33.8 %).
# The rectangle weights are trained in fp32. The physics check's best 4 epochs are checked again on 500-600
# fresh steps (--recheck-top 4), and training seed 1 is the one shipped: on 2026-12-25, at c78c960, on an
# AVX-512 CPU, seeds 0, 1 and 2 kept epochs whose recheck read 77.2 % of 575, 82.6 % of 539 and 78.0 % of 576
# against the weights before's 84.8 % of 527; seed 1 alone was within one standard error, and its deeper
# calibration read 87.7 % of 513 against their 87.7 % of 512 (results/reference/c78c960/ggcnn-recheck/).
# The weights before were trained at aa9d75c+modified without the recheck (in git history at d6d66d0).
$PY -m harness train --policy rectangle --data data/train-rims --epochs 12 --lr-halvings 2 --pos-weight 20 \
  --precision fp32 --recheck-top 4 --workers 2 --seed 1 --out results/train-rectangle

cp results/train-rectangle/rectangle.pt results/train-rectangle/rectangle.card.json policies/weights/
cp results/train-rectangle/training_curve.png policies/weights/rectangle.training_curve.png

# Its width factor, chosen in physics on the 'train' objects (never the evaluation seeds)
# among 0.7, 0.85, 1, 1.15, 1.3 and 1.45, and written on its card as "widen" with every factor's figures in
# "widen_calibration", with the hand each is reported with.
$PY -m harness calibrate --policy rectangle --gripper parallel --workers 2 --out results/calibrate-rectangle

# Then, with that factor, its confidence blur (the Gaussian's standard deviation in pixels
# before the map's pixels are ranked; the released codes use 1, GG-CNN's 2) among 1, 2, 4, 6 and 8, the
# same way, written on its card as "blur" with every value's figures in "blur_calibration".
$PY -m harness calibrate --policy rectangle --gripper parallel --option blur --workers 2 --out results/calibrate-rectangle

# Then, with both, the factor of the wider copy that follows each candidate (1: none), written on the card
# as "wider" with every value's figures in "wider_calibration".
$PY -m harness calibrate --policy rectangle --gripper parallel --option wider --workers 2 --out results/calibrate-rectangle

# Then whether each confident region is read from its centre outwards (1) or pixel by pixel (0), written on
# the card as "centre" with its figures in "centre_calibration".
$PY -m harness calibrate --policy rectangle --gripper parallel --option centre --values 0 1 --workers 2 \
  --out results/calibrate-rectangle
# And whether the harness executes a grasp whose descent something other than the floor stops within N depth
# steps of the surface only where no later candidate comes down deeper (1 or 10) or the first that converts
# (0), written on the card as "deeper" with its figures in "deeper_calibration" (for the shipped weights: 0,
# at c78c960 over 0 and 1, and again at e03f41c over 0, 1 and 10; centre chose 1).
$PY -m harness calibrate --policy rectangle --gripper parallel --per-hand --option deeper --values 0 1 10 \
  --protocols single clutter5 clutter10 --seeds 2 --workers 2 --out results/calibrate-rectangle-deeper10
