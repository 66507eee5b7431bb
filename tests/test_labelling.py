"""The ground-truth labeller on synthetic depth images whose right answer is known."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from harness.contract import CameraIntrinsics, JawGeometry, Observation
from harness.learning.labelling import ANY, ONE_WAY, SYMMETRIC, GraspLabels, LabelSettings, angle_bin, label_observation

FLOOR_Z = 0.02
CAMERA_Z = 0.85
JAWS = JawGeometry(d1=0.021, d2=0.083, jaw_thickness=0.02, max_opening=0.12, reach_below_tcp=0.0166,
                   palm_clearance=0.043)
INTRINSICS = CameraIntrinsics()


def _world(scene_boxes, discs=()):
    """Depth and segmentation of axis-aligned boxes (x0, x1, y0, y1, height) and discs (x, y, r, height)
    on the floor, seen from straight above (image u = world x, image v = -world y)."""
    v, u = np.mgrid[0:INTRINSICS.height, 0:INTRINSICS.width].astype(float)
    floor_depth = CAMERA_Z - FLOOR_Z
    x = (u - INTRINSICS.cx) * floor_depth / INTRINSICS.fx
    y = -(v - INTRINSICS.cy) * floor_depth / INTRINSICS.fy
    height = np.zeros_like(x)
    segmentation = np.full(x.shape, -1, np.int32)
    shapes = [(lambda b: (x >= b[0]) & (x <= b[1]) & (y >= b[2]) & (y <= b[3]), b[4]) for b in scene_boxes]
    shapes += [(lambda d: np.hypot(x - d[0], y - d[1]) <= d[2], d[3]) for d in discs]
    for index, (box, _) in enumerate(zip(list(scene_boxes) + list(discs), shapes, strict=True)):
        inside = shapes[index][0](box)
        height[inside] = shapes[index][1]
        segmentation[inside] = index
    depth = (floor_depth - height).astype(np.float32)
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.0, 0.0, CAMERA_Z]
    observation = Observation(np.zeros((*x.shape, 3), np.uint8), depth, INTRINSICS, pose, 0.0)
    return observation, segmentation


def _centre_label(labels: GraspLabels, u: float, v: float) -> int:
    return int(np.argmin(np.hypot(labels.cols - u, labels.rows - v)))


def test_a_free_bar_gets_symmetric_labels_across_it_along_its_axis():
    observation, segmentation = _world([(-0.04, 0.04, -0.01, 0.01, 0.03)])
    labels = label_observation(observation, segmentation, JAWS, FLOOR_Z)
    assert len(labels) > 50
    assert set(labels.kind.tolist()) == {SYMMETRIC}
    # The bar lies along image u, so the jaws close along v: theta is 90 or 270 degrees.
    assert np.allclose(np.sin(labels.theta) ** 2, 1.0, atol=0.02)
    metres_per_px = (CAMERA_Z - FLOOR_Z - 0.03) / INTRINSICS.fx
    across = np.abs(labels.rows - INTRINSICS.cy) * metres_per_px
    along = np.abs(labels.cols - INTRINSICS.cx) * metres_per_px
    assert across.max() <= 0.005 + metres_per_px  # the region is at most L = 1 cm wide
    assert along.max() <= 0.03 + 2 * metres_per_px
    # The chord, plus the region's width and two pixels each side, so jaws land beside the bar from anywhere in it,
    # widened by the tolerance for a network's width error.
    padded = 0.02 + 0.01 + 4 * metres_per_px
    assert np.allclose(labels.width_px * metres_per_px, padded * (1 + LabelSettings().width_tolerance), atol=0.003)
    first = label_observation(observation, segmentation, JAWS, FLOOR_Z, LabelSettings.first())
    assert np.allclose(first.width_px * metres_per_px, padded, atol=0.003)
    # A shorter axis: grasps nearer the centre only (a parallel jaw drops a bar grasped far from its centre).
    shorter = replace(LabelSettings(), axis_half_length_m=0.015)
    near = label_observation(observation, segmentation, JAWS, FLOOR_Z, shorter)
    near_along = np.abs(near.cols - INTRINSICS.cx) * metres_per_px
    assert near_along.max() <= 0.015 + 2 * metres_per_px < along.max()
    for row in range(len(labels)):
        assert labels.angles[row].sum() == 2
        assert labels.angles[row, angle_bin(labels.theta[row])]


def test_a_band_whose_edge_would_put_a_jaw_on_a_neighbour_is_not_labelled():
    # A post 6 mm beyond the bar's side: a jaw's footprint clears it from the middle of the bands
    # beside it, not from their far edges, 5 mm further out.
    bar = (-0.04, 0.04, -0.01, 0.01, 0.03)
    middle_only = replace(LabelSettings(), band_edges=False)
    observation, segmentation = _world([bar])
    assert len(label_observation(observation, segmentation, JAWS, FLOOR_Z)) == len(
        label_observation(observation, segmentation, JAWS, FLOOR_Z, middle_only))
    observation, segmentation = _world([bar, (-0.005, 0.005, 0.016, 0.026, 0.05)])
    checked = label_observation(observation, segmentation, JAWS, FLOOR_Z)
    assert 0 < len(checked) < len(label_observation(observation, segmentation, JAWS, FLOOR_Z, middle_only))


def _refused_pixels(labels: GraspLabels, observation) -> int:
    """Labelled pixels one of whose own grasps (each admissible way) the conversion refuses."""
    from harness.contract import ImageGrasp
    from harness.trials.conversion import image_to_world

    refused = 0
    for row in range(len(labels)):
        ways = [float(labels.theta[row])] + ([float(labels.theta[row]) + math.pi] if labels.kind[row] == SYMMETRIC
                                             else [])
        refused += not all(image_to_world(ImageGrasp(float(labels.cols[row]), float(labels.rows[row]), way,
                                                     float(labels.width_px[row])), observation, JAWS, FLOOR_Z).ok
                           for way in ways)
    return refused


def test_every_pixel_keeps_only_labels_whose_own_grasps_convert():
    # Checked at the bands' middles only, the bar beside a post has pixels whose jaw lands on the post.
    observation, segmentation = _world([(-0.04, 0.04, -0.01, 0.01, 0.03), (-0.005, 0.005, 0.016, 0.026, 0.05)])
    middle_only = replace(LabelSettings(), band_edges=False)
    loose = label_observation(observation, segmentation, JAWS, FLOOR_Z, middle_only)
    checked = label_observation(observation, segmentation, JAWS, FLOOR_Z, replace(middle_only, every_pixel=True))
    assert _refused_pixels(loose, observation) > 0
    assert _refused_pixels(checked, observation) == 0 and 0 < len(checked) < len(loose)
    assert {ONE_WAY, SYMMETRIC} <= set(checked.kind.tolist())  # one way only where the other fails
    for row in range(len(checked)):
        assert checked.angles[row].sum() == (2 if checked.kind[row] == SYMMETRIC else 1)
        assert checked.angles[row, angle_bin(checked.theta[row])]


def test_a_neighbour_on_one_side_makes_a_one_way_label_pointing_at_it():
    # Two posts 3 cm either side of the bar's middle, 1.5 cm beyond its +y side: room for the single
    # finger's 21 mm jaw between them, not for the paired fingers' 83 mm.
    posts = [(-0.04, -0.025, 0.027, 0.04, 0.05), (0.025, 0.04, 0.027, 0.04, 0.05)]
    observation, segmentation = _world([(-0.04, 0.04, -0.01, 0.01, 0.03), *posts])
    labels = label_observation(observation, segmentation, JAWS, FLOOR_Z)
    bar = labels.object_index == 0
    centre = _centre_label(GraspLabels(*(getattr(labels, n)[bar] for n in (
        "rows", "cols", "angles", "width_px", "kind", "theta", "object_index"))), INTRINSICS.cx, INTRINSICS.cy)
    assert labels.kind[bar][centre] == ONE_WAY
    # +y in the world is image up: the arrow (toward the d1 jaw, the side with less room) points up.
    assert labels.theta[bar][centre] == pytest.approx(math.pi / 2, abs=0.05)


def test_a_round_part_gets_any_angle_labels_at_its_centre():
    observation, segmentation = _world([], discs=[(0.0, 0.0, 0.03, 0.04)])
    labels = label_observation(observation, segmentation, JAWS, FLOOR_Z)
    assert len(labels) > 10
    assert set(labels.kind.tolist()) == {ANY}
    assert labels.angles.all()
    metres_per_px = (CAMERA_Z - FLOOR_Z - 0.04) / INTRINSICS.fx
    assert np.hypot(labels.cols - INTRINSICS.cx, labels.rows - INTRINSICS.cy).max() * metres_per_px <= 0.0055


def test_a_cup_gets_one_way_labels_across_its_rim_pointing_inside():
    # A cup seen from above: a rim 35-45 mm from its centre round a hollow whose bottom lies 70 mm below it,
    # out of the pads' reach. A grasp at its centre would be refused (eq. 11: the jaws land on the rim).
    outer, inner, top = 0.045, 0.035, 0.08
    observation, segmentation = _world([], discs=[(0.0, 0.0, outer, top)])
    metres_per_px = (CAMERA_Z - FLOOR_Z - top) / INTRINSICS.fx
    v, u = np.mgrid[0:INTRINSICS.height, 0:INTRINSICS.width].astype(float)
    hollow = np.hypot(u - INTRINSICS.cx, v - INTRINSICS.cy) * metres_per_px <= inner
    depth = observation.depth.copy()
    depth[hollow] = CAMERA_Z - FLOOR_Z - 0.01
    labels = label_observation(replace(observation, depth=depth), segmentation, JAWS, FLOOR_Z)
    assert len(labels) > 50 and set(labels.kind.tolist()) == {ONE_WAY}
    offset_u, offset_v = labels.cols - INTRINSICS.cx, labels.rows - INTRINSICS.cy
    radius = np.hypot(offset_u, offset_v) * metres_per_px
    assert radius.min() >= inner - 2 * metres_per_px and radius.max() <= outer + 2 * metres_per_px
    # The arrow points from the rim toward the cup's centre (image angles: counter-clockwise from +u, up is -v).
    inward = np.arctan2(offset_v, -offset_u)
    assert np.all(np.cos(labels.theta - inward) > np.cos(np.radians(10)))
    wall_px = (outer - inner) / metres_per_px
    assert np.all(labels.width_px > wall_px) and np.all(labels.width_px * metres_per_px < 0.05)


def test_parts_wider_than_the_hand_opens_get_no_label():
    observation, segmentation = _world([(-0.09, 0.09, -0.08, 0.08, 0.03)])
    assert len(label_observation(observation, segmentation, JAWS, FLOOR_Z)) == 0


def test_labels_round_trip_through_arrays_and_write_the_released_text_format():
    observation, segmentation = _world([(-0.04, 0.04, -0.01, 0.01, 0.03)], discs=[(0.1, 0.1, 0.02, 0.03)])
    labels = label_observation(observation, segmentation, JAWS, FLOOR_Z, LabelSettings())
    back = GraspLabels.from_arrays(labels.arrays())
    for name in ("rows", "cols", "angles", "width_px", "kind", "theta", "object_index"):
        assert np.array_equal(getattr(back, name), getattr(labels, name))
    fields = {len(line.split()) for line in labels.text_lines()}
    assert fields == {3, 5}  # any-angle (disc) and symmetric (bar) lines
