"""Non-learned baselines, so that the harness is useful before any weights exist.

Both see only the depth image (and intrinsics, camera pose); neither knows where the bin
floor is, so both estimate it as the most common surface height in view.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation, Policy, surface_heights

ABOVE_FLOOR_M = 0.006
"""A pixel more than this above the estimated floor belongs to something on it."""


def floor_height(heights: np.ndarray) -> float:
    """The most common surface height: the bin floor, which fills most of the overhead view."""
    valid = heights[np.isfinite(heights)]
    counts, edges = np.histogram(valid, bins=np.arange(valid.min(), valid.max() + 0.002, 0.002))
    peak = int(np.argmax(counts))
    return float(valid[(valid >= edges[peak]) & (valid < edges[peak + 1])].mean())


def _object_mask(observation: Observation) -> tuple[np.ndarray, np.ndarray, float]:
    heights = surface_heights(observation)
    floor = floor_height(heights)
    # Walls stand far above household objects and touch the image border: the connected parts that
    # touch the border are the bin and the table, not objects.
    above = np.nan_to_num(heights, nan=-np.inf) > floor + ABOVE_FLOOR_M
    labels, _ = ndimage.label(above)
    border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0], labels[:, -1]]))) - {0}
    mask = above & ~np.isin(labels, list(border))
    return mask, heights, floor


class RandomPolicy(Policy):
    """The lower bound: a uniformly random pixel on something above the bin floor, random angle and width."""

    name = "random"
    inputs = "depth"

    def __init__(self, candidates: int = 20) -> None:
        """Its random numbers come from :meth:`Policy.reset`, which the runner calls before every step
        with a generator of the set's seed and the step: a resumed run draws the same grasps."""
        self.candidates = candidates

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        mask, _, _ = _object_mask(observation)
        rows, cols = np.nonzero(mask)
        if len(rows) == 0:
            return []
        metres_per_px = float(np.median(observation.depth[mask])) / observation.intrinsics.fx
        picks = self.rng.integers(0, len(rows), self.candidates)
        return [ImageGrasp(float(cols[i]), float(rows[i]), float(self.rng.uniform(0, 2 * math.pi)),
                           float(self.rng.uniform(0.02, 0.09)) / metres_per_px,
                           confidence=float(self.rng.uniform(0.5, 1)))
                for i in picks]


class HeuristicPolicy(Policy):
    """Segment what stands above the floor; grasp the highest segment across its narrowest axis."""

    name = "heuristic"
    inputs = "depth"

    def __init__(self, min_pixels: int = 60) -> None:
        self.min_pixels = min_pixels

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        mask, heights, _ = _object_mask(observation)
        labels, _ = ndimage.label(mask)
        sizes = np.bincount(labels.ravel())
        segments = []
        big = np.nonzero(sizes >= self.min_pixels)[0]
        for label in big[big > 0]:  # only the segments big enough: depth noise makes thousands of specks
            rows, cols = np.nonzero(labels == label)
            segments.append((float(np.nanmax(heights[rows, cols])), rows, cols))
        segments.sort(key=lambda s: -s[0])
        candidates = []
        for rank, (_, rows, cols) in enumerate(segments):
            points = np.stack([cols, rows], axis=1).astype(float)
            centre = points.mean(axis=0)
            _, vectors = np.linalg.eigh(np.cov((points - centre).T))
            for turn, axis in enumerate((vectors[:, 0], vectors[:, 1])):  # narrowest axis first
                extent = points @ axis
                width = float(np.ptp(extent)) + 2.0
                middle = centre + axis * ((extent.max() + extent.min()) / 2 - centre @ axis)
                theta = math.atan2(-axis[1], axis[0]) % (2 * math.pi)
                confidence = max(0.51, 0.99 - 0.05 * rank - 0.02 * turn)
                for arrow in (theta, (theta + math.pi) % (2 * math.pi)):
                    candidates.append(ImageGrasp(float(middle[0]), float(middle[1]), arrow, width,
                                                 confidence=confidence))
                    confidence -= 0.001
        return candidates
