"""An external policy, as a third party would ship it: a package that registers a class under the
``harness.policies`` entry-point group. Nothing in the harness names it."""

from __future__ import annotations

import math

import numpy as np

from harness.contract import ImageGrasp, Policy, surface_heights


class TallestPointPolicy(Policy):
    """Grasps the highest point in view, with the jaws along the image's rows."""

    name = "tallest-point"
    representation = "image grasp"
    inputs = "depth"

    def plan(self, observation, jaws, ground_truth=None):
        heights = surface_heights(observation)
        row, col = np.unravel_index(np.nanargmax(heights), heights.shape)
        width_px = 0.09 * observation.intrinsics.fx / float(observation.depth[row, col])
        return [ImageGrasp(float(col), float(row), theta, width_px, confidence=0.9 - 0.1 * k)
                for k, theta in enumerate((0.0, math.pi / 2, math.pi, 3 * math.pi / 2))]
