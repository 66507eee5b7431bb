"""Do the training warps turn the angle labels with the image? For held-out scenes of data/train-ep15, warp
labels and segmentation alike, and count where a label's own direction (y up, as the labeller draws it)
crosses its object by the narrower chord than the mirrored direction does.

    python results/reference/angles/warp_check.py
"""
import math
import sys

import numpy as np

sys.path.insert(0, ".")
from harness.learning.dataset import load_sample, scene_files
from harness.learning.training import Warp, warp_image, warp_labels


def chord(mask: np.ndarray, row: int, col: int, dx: float, dy: float) -> int:
    """Pixels of ``mask`` on the line through (row, col) along (dx, dy), both ways, until it leaves the mask."""
    length = 0
    for sign in (1, -1):
        for t in range(1, 200):
            x, y = round(col + sign * t * dx), round(row + sign * t * dy)
            if not (0 <= y < mask.shape[0] and 0 <= x < mask.shape[1]) or not mask[y, x]:
                break
            length += 1
    return length


for rotation, flip in ((0, False), (30, False), (-30, False), (0, True), (25, True)):
    own, mirrored = [], []
    for path in scene_files("data/train-ep15", "val")[:12]:
        sample = load_sample(path)
        warp = Warp((319.5, 239.5), 224, math.radians(rotation), 1.0, flip)
        targets = warp_labels(sample.labels, sample.observation.depth.shape, warp)
        segmentation = warp_image(sample.segmentation.astype(float), warp, order=0)
        rows, cols = np.nonzero(targets.confidence)
        for row, col in list(zip(rows, cols, strict=False))[::9]:
            bins = np.nonzero(targets.angles[:, row, col])[0]
            if len(bins) == 0 or len(bins) > 2:
                continue
            theta = (bins[0] + 0.5) * 2 * math.pi / targets.angles.shape[0]
            mask = segmentation == segmentation[row, col]
            own.append(chord(mask, row, col, math.cos(theta), -math.sin(theta)))
            mirrored.append(chord(mask, row, col, math.cos(theta), math.sin(theta)))
    a, b = np.array(own), np.array(mirrored)
    print(f"rotation {rotation:+d}, flip {flip}: {len(a)} pixels; own direction narrower in {(a < b).mean():.2f}, "
          f"mirrored in {(b < a).mean():.2f}")
