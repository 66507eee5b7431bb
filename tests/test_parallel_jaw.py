"""The hand below the palm is checked where it is: the pads, the knuckles, the parallel jaw's frozen finger 3."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.contract import CameraIntrinsics, HandPart, ImageGrasp, JawGeometry, Observation, world_to_pixel
from harness.sim import assets
from harness.sim.camera import OverheadCamera
from harness.sim.execution import Executor, Outcome
from harness.sim.grippers import make_gripper
from harness.sim.scene import Scene
from harness.trials.conversion import eq11_screen, image_to_world

K = CameraIntrinsics(width=200, height=160, fx=200.0, fy=200.0)
CAMERA_Z = 0.8


def _seen(heights: np.ndarray, k: CameraIntrinsics = K) -> Observation:
    """The observation of a camera at CAMERA_Z looking straight down at these world heights."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.0, 0.0, CAMERA_Z]
    return Observation(np.zeros((k.height, k.width, 3), np.uint8), (CAMERA_Z - heights).astype(np.float32), k, pose,
                       0.0)


def _boxes(boxes: list[tuple[float, float, float, float, float]], k: CameraIntrinsics = K) -> Observation:
    """A floor at z = 0 with boxes (x0, x1, y0, y1, height), seen straight down from CAMERA_Z."""
    heights = np.zeros((k.height, k.width))
    v, u = np.mgrid[0:k.height, 0:k.width]
    for x0, x1, y0, y1, h in boxes:
        x, y = (u - k.cx) * (CAMERA_Z - h) / k.fx, -(v - k.cy) * (CAMERA_Z - h) / k.fy
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        heights[inside] = np.maximum(heights[inside], h)
    return _seen(heights, k)


def _solid_boxes(boxes: list[tuple[float, float, float, float, float]]) -> Observation:
    """As :func:`_boxes`, with each box's sides seen too: every pixel's ray stops at the first box it enters."""
    v, u = np.mgrid[0:K.height, 0:K.width]
    heights = np.zeros((K.height, K.width))
    for z in np.arange(0.15, 0.0, -0.0005):  # down each ray: the first (highest) point inside a box
        x, y = (u - K.cx) * (CAMERA_Z - z) / K.fx, -(v - K.cy) * (CAMERA_Z - z) / K.fy
        for x0, x1, y0, y1, h in boxes:
            inside = (heights == 0) & (z <= h) & (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
            heights[inside] = z
    return _seen(heights)


def _side_finger(across: tuple[float, float], along: tuple[float, float], z: float) -> HandPart:
    """A part hanging ``z`` from the TCP over a jaw-frame rectangle, the same at every opening."""
    xs, ys = np.meshgrid(np.arange(*along, 0.0015), np.arange(*across, 0.0015), indexing="ij")
    cells = np.column_stack([xs.ravel(), ys.ravel(), np.full(xs.size, z)])
    return HandPart("finger 3", np.array([0.0, 0.2]), np.stack([cells, cells]))


def test_a_neighbour_that_only_a_side_finger_lands_on_is_refused_naming_it():
    jaws = JawGeometry(d1=0.02, d2=0.06, jaw_thickness=0.02, max_opening=0.12, reach_below_tcp=0.015,
                       palm_clearance=0.04, parts=(_side_finger((-0.075, -0.045), (-0.055, -0.005), -0.005),))
    # The target, and a taller neighbour 45-80 mm to the right of the arrow (world -y): beyond the d2
    # footprint (30 mm either side of the jaw line) and the palm check, under the side finger only.
    observation = _boxes([(-0.02, 0.02, -0.02, 0.02, 0.05), (-0.05, 0.0, -0.08, -0.045, 0.06)])
    grasp = ImageGrasp(u=K.cx, v=K.cy, theta=0.0, width_px=0.04 * K.fx / (CAMERA_Z - 0.05))
    unchecked = image_to_world(grasp, observation, dataclasses.replace(jaws, parts=()), floor_z=0.0)
    assert unchecked.ok, unchecked.reason
    checked = image_to_world(grasp, observation, jaws, floor_z=0.0)
    assert not checked.ok and "finger 3" in checked.reason
    assert checked.reason.startswith("the pads would not reach")  # after eq. 11, so the screen passes it
    assert eq11_screen([grasp], observation, floor_z=0.0).all()
    assert checked.heights["lowest_tcp_finger_3"] == pytest.approx(0.06 + 0.005 + 0.003, abs=1e-6)
    # Mirrored (the arrow the other way), the side finger is over the other side of the jaw line: free.
    mirrored = image_to_world(dataclasses.replace(grasp, theta=np.pi), observation, jaws, floor_z=0.0)
    assert mirrored.ok, mirrored.reason


def test_a_part_over_a_tall_top_off_the_image_centre_is_found_where_the_top_really_is():
    # 12 cm off the optical axis, a 10 cm wall's top lies farther out in the image than the grasp's depth
    # scale puts the cells of finger 3 (45-75 mm right of the arrow, world -y): where that scale reads,
    # the image shows the wall's inner face, low down. The cells are looked for where they are.
    jaws = JawGeometry(d1=0.02, d2=0.06, jaw_thickness=0.02, max_opening=0.12, reach_below_tcp=0.015,
                       palm_clearance=0.04, parts=(_side_finger((-0.075, -0.045), (-0.055, -0.005), -0.005),))
    target = (-0.02, 0.02, -0.14, -0.10, 0.05)
    grasp = ImageGrasp(u=K.cx, v=K.cy + 0.12 * K.fy / (CAMERA_Z - 0.05), theta=0.0,
                       width_px=0.04 * K.fx / (CAMERA_Z - 0.05))
    assert image_to_world(grasp, _solid_boxes([target]), jaws, floor_z=0.0).ok
    over = image_to_world(grasp, _solid_boxes([target, (-0.1, 0.1, -0.3, -0.19, 0.10)]), jaws, floor_z=0.0)
    assert not over.ok and "finger 3 would come down on something first" in over.reason
    # Found at the wall's top: above the highest TCP at which the pads still reach below the grasp point.
    assert over.heights["lowest_tcp_finger_3"] > 0.05 - 0.005 + 0.015 + 0.003
    beside = image_to_world(grasp, _solid_boxes([target, (-0.1, 0.1, -0.3, -0.205, 0.10)]), jaws, floor_z=0.0)
    assert beside.ok, beside.reason  # a centimetre farther out, the finger passes it


@pytest.mark.slow
def test_the_parts_are_measured_from_the_compiled_hands():
    for name in ("parallel", "three-finger"):
        fingers = {"finger 1", "finger 2", "finger 3"}
        gripper = make_gripper(name)
        Scene([], gripper=gripper)
        jaws = gripper.jaws()
        assert {part.name for part in jaws.parts} == fingers
        for part in jaws.parts:
            assert np.all(np.diff(part.openings) > 0)
            assert np.nanmin(part.cells[:, :, 2]) < jaws.palm_clearance  # each reaches below the palm
    parallel = make_gripper("parallel")
    Scene([], gripper=parallel)
    finger_3 = next(part for part in parallel.jaws().parts if part.name == "finger 3")
    for opening in (0.03, 0.06, 0.09, 0.12):
        cells = finger_3.at(opening)
        # Frozen finger 3 hangs to the right of the jaw line, reaching 20 mm past the d2 footprint, and below the TCP.
        assert cells[:, 1].max() < -0.02 and cells[:, 1].min() < -parallel.d2 / 2 - 0.02
        assert cells[:, 2].min() < 0.0


@pytest.mark.slow
def test_the_single_pad_is_checked_where_it_is_beside_its_footprint():
    # The KG-3's single pad does not sit on the jaw line: at a 66 mm gap it spans 13.5 mm to the right
    # of the arrow (world -y) and 9 mm to its left, so a neighbour 11.5-13.8 mm to the right, outside
    # the d1 footprint (10.5 mm either side), is under the pad. Seen at 0.5 mm a pixel.
    fine = CameraIntrinsics(width=400, height=400, fx=1500.0, fy=1500.0)
    gripper = make_gripper("three-finger")
    Scene([], gripper=gripper)
    jaws = gripper.jaws()
    target = (-0.02, 0.02, -0.02, 0.02, 0.05)
    grasp = ImageGrasp(u=fine.cx, v=fine.cy, theta=0.0, width_px=0.046 * fine.fx / (CAMERA_Z - 0.05))
    beside = _boxes([target, (0.030, 0.036, -0.0138, -0.0115, 0.05)], fine)
    assert image_to_world(grasp, beside, dataclasses.replace(jaws, pads=()), floor_z=0.0).ok  # the footprints pass it
    checked = image_to_world(grasp, beside, jaws, floor_z=0.0)
    assert not checked.ok and checked.reason == "a jaw's footprint or pad is blocked at the grasp point's height"
    assert checked.heights["pads_lowest_tcp"] > 0.05 + 0.015  # the pad's lowest cells sit on the neighbour's top
    farther = _boxes([target, (0.030, 0.036, -0.0188, -0.0165, 0.05)], fine)
    assert image_to_world(grasp, farther, jaws, floor_z=0.0).ok  # 5 mm farther out, the pad misses it


@pytest.mark.slow
def test_each_holding_pad_is_measured_as_low_as_it_reaches_and_beside_the_jaw_line():
    for name in ("parallel", "three-finger"):
        gripper = make_gripper(name)
        Scene([], gripper=gripper)
        jaws = gripper.jaws()
        pads = {pad.name: pad for pad in jaws.pads}
        assert set(pads) == {f"pad {finger}" for finger in gripper.pad_fingers}
        for opening in (0.03, 0.06, 0.09):
            cells = pads["pad 1"].at(opening)
            assert cells[:, 2].min() == pytest.approx(-gripper.reach_below_tcp(opening), abs=0.002), (name, opening)
            assert cells[:, 1].min() < -jaws.d1 / 2  # past the d1 footprint, to the right of the line
            assert cells[:, 0].min() < opening / 2  # leaning in below the gap (or, at a wide gap, its edge)


def _object(name: str) -> assets.ObjectAsset:
    return assets.load_object(assets.catalog()[name])


@pytest.mark.slow
def test_finger_3_on_a_neighbour_is_refused_and_blocks_the_hand_when_unchecked():
    # The can stands 65-125 mm to the side of the jaw line (beyond the d2 footprint), 18 mm taller than the ball.
    names_and_xy = [("056_tennis_ball", 0.0, 0.0), ("010_potted_meat_can", -0.03, -0.095)]
    scene = Scene([_object(name) for name, _, _ in names_and_xy], gripper=make_gripper("parallel"))
    for index, (_, x, y) in enumerate(names_and_xy):
        scene.set_object_pose(index, [x, y, scene.arena.floor_z + scene.objects[index].extents[2] / 2 + 0.002],
                              [1, 0, 0, 0])
    scene.settle()
    camera = OverheadCamera(scene)
    try:
        observation = camera.observe(rgb=False)
    finally:
        camera.close()
    ball = scene.ground_truth().vertices[0]
    centre, top, width = scene.object_position(0), float(ball[:, 2].max()), float(np.ptp(ball[:, 0]))
    # Across the ball along world x, the arrow to +x: finger 3 hangs over world -y, over the can.
    points = np.array([[centre[0], centre[1], top], [centre[0] + width / 2, centre[1], top],
                       [centre[0] - width / 2, centre[1], top]])
    pixels = world_to_pixel(points, observation.intrinsics, observation.camera_pose)
    du, dv = pixels[1] - pixels[2]
    grasp = ImageGrasp(float(pixels[0, 0]), float(pixels[0, 1]), float(np.arctan2(-dv, du)), float(np.hypot(du, dv)))
    jaws = scene.gripper.jaws()
    checked = image_to_world(grasp, observation, jaws, scene.arena.floor_z)
    assert not checked.ok and "finger 3" in checked.reason
    unchecked = image_to_world(grasp, observation, dataclasses.replace(jaws, parts=()), scene.arena.floor_z)
    assert unchecked.ok, unchecked.reason
    record = Executor(scene).attempt(unchecked.grasp)
    assert record.outcome is Outcome.BLOCKED
    assert "finger 3" in record.detail and "010_potted_meat_can" in record.detail


@pytest.mark.slow
def test_the_jaw_geometry_keeps_its_pads_and_parts_through_arrays():
    gripper = make_gripper("parallel")
    Scene([], gripper=gripper)
    jaws = gripper.jaws()
    back = JawGeometry.from_arrays(jaws.to_arrays())
    for kept, original in ((back.parts, jaws.parts), (back.pads, jaws.pads)):
        assert [p.name for p in kept] == [p.name for p in original] and original
        for a, b in zip(kept, original, strict=True):
            np.testing.assert_array_equal(a.cells, b.cells)
    older = {k: v for k, v in jaws.to_arrays().items() if not k.startswith("pad_")}  # a dataset from before pads
    assert JawGeometry.from_arrays(older).pads == ()
