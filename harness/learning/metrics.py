"""The detection metric: is a predicted grasp correct against the labels? (pure geometry)

Cornell-style, as AFFGA-Net's code scores it: the predicted grasp is a rectangle as long as its
width and ``side_px`` (30) across; it is correct if some label within ``radius_px`` (30) of its
centre admits an angle within 30 degrees of its own and the label's rectangle (the label's width,
at that angle) overlaps it with a Jaccard index of at least 0.25. Arrow angles compare modulo
2 pi (an OAR's single finger has a side); rectangle angles modulo pi.
"""

from __future__ import annotations

import math

import numpy as np

from harness.contract import ImageGrasp
from harness.learning.labelling import GraspLabels, bin_centres


def rectangle_polygon(u: float, v: float, theta: float, length: float, side: float) -> np.ndarray:
    """(4, 2) corners in pixels (v down) of a rectangle along an image angle."""
    along = np.array([math.cos(theta), -math.sin(theta)]) * length / 2
    across = np.array([-along[1], along[0]]) / max(length / 2, 1e-9) * side / 2
    centre = np.array([u, v])
    return np.array([centre + along + across, centre + along - across,
                     centre - along - across, centre - along + across])


def polygon_area(polygon: np.ndarray) -> float:
    if len(polygon) < 3:
        return 0.0
    x, y = polygon[:, 0], polygon[:, 1]
    return float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) / 2)


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _clip(subject: np.ndarray, clipper: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of a convex polygon inside another convex polygon."""
    orientation = np.sign(_cross(clipper[1] - clipper[0], clipper[2] - clipper[1])) or 1.0
    output = list(subject)
    for i in range(len(clipper)):
        a, b = clipper[i], clipper[(i + 1) % len(clipper)]
        inputs, output = output, []
        if not inputs:
            break

        def inside(p, a=a, b=b):
            return orientation * _cross(b - a, p - a) >= -1e-9

        for j in range(len(inputs)):
            p, q = inputs[j], inputs[(j + 1) % len(inputs)]
            if inside(q):
                if not inside(p):
                    output.append(_intersection(p, q, a, b))
                output.append(q)
            elif inside(p):
                output.append(_intersection(p, q, a, b))
    return np.array(output)


def _intersection(p, q, a, b) -> np.ndarray:
    r, s = q - p, b - a
    denominator = _cross(r, s)
    if abs(denominator) < 1e-12:
        return q
    return p + r * (_cross(a - p, s) / denominator)


def jaccard(first: np.ndarray, second: np.ndarray) -> float:
    """Intersection over union of two convex polygons."""
    overlap = polygon_area(_clip(first, second))
    union = polygon_area(first) + polygon_area(second) - overlap
    return overlap / union if union > 0 else 0.0


def angle_difference(a: float | np.ndarray, b: float | np.ndarray, period: float) -> np.ndarray:
    d = np.abs((np.asarray(a) - np.asarray(b)) % period)
    return np.minimum(d, period - d)


def grasp_correct(grasp: ImageGrasp, labels: GraspLabels, symmetric: bool = False, radius_px: float = 30.0,
                  side_px: float = 30.0, max_angle_deg: float = 30.0, min_jaccard: float = 0.25,
                  max_labels: int = 200) -> bool:
    near = np.nonzero(np.hypot(labels.cols - grasp.u, labels.rows - grasp.v) <= radius_px)[0]
    if len(near) == 0:
        return False
    if len(near) > max_labels:
        near = near[np.linspace(0, len(near) - 1, max_labels).astype(int)]
    period = math.pi if symmetric else 2 * math.pi
    centres = bin_centres(labels.angles.shape[1])
    predicted = rectangle_polygon(grasp.u, grasp.v, grasp.theta, grasp.width_px, side_px)
    limit = math.radians(max_angle_deg) + math.pi / labels.angles.shape[1]  # a bin's half width of slack
    for index in near:
        admissible = centres[labels.angles[index]]
        if len(admissible) == 0:
            continue
        errors = angle_difference(admissible, grasp.theta, period)
        best = int(np.argmin(errors))
        if errors[best] > limit:
            continue
        theta = grasp.theta if len(admissible) == len(centres) else float(admissible[best])
        label = rectangle_polygon(float(labels.cols[index]), float(labels.rows[index]), theta,
                                  float(labels.width_px[index]), side_px)
        if jaccard(predicted, label) >= min_jaccard:
            return True
    return False


def detection_metric(policy, files, jaws, symmetric: bool = False) -> dict:
    """Top-1 correct fraction of a policy over dataset scenes, with how many proposed nothing."""
    from harness.learning.dataset import load_sample

    correct = empty = 0
    for path in files:
        sample = load_sample(path)
        candidates = [c for c in policy.plan(sample.observation, jaws) if c.confidence > 0.5]
        if not candidates:
            empty += 1
            continue
        correct += grasp_correct(max(candidates, key=lambda c: c.confidence), sample.labels, symmetric)
    return {"scenes": len(files), "top1_correct": correct / max(1, len(files)), "no_candidate": empty}
