"""Image-plane grasp conversion on synthetic depth images (no simulator)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from harness.contract import CameraIntrinsics, ImageGrasp, JawGeometry, Observation, WorldGrasp
from harness.trials.conversion import ConversionSettings, image_to_world

K = CameraIntrinsics(width=200, height=160, fx=200.0, fy=200.0)
CAMERA_Z = 0.8
JAWS = JawGeometry(d1=0.02, d2=0.06, jaw_thickness=0.02, max_opening=0.12, reach_below_tcp=0.015)


def _looking_down() -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.0, 0.0, CAMERA_Z]
    return pose


def _scene(boxes: list[tuple[float, float, float, float, float]]) -> Observation:
    """A flat floor at z = 0 with boxes (x0, x1, y0, y1, height) in world metres."""
    heights = np.zeros((K.height, K.width))
    v, u = np.mgrid[0 : K.height, 0 : K.width]
    for x0, x1, y0, y1, h in boxes:
        # A point of height h at (x, y) appears at u = cx + fx x / (Z - h), v = cy - fy y / (Z - h).
        x = (u - K.cx) * (CAMERA_Z - h) / K.fx
        y = -(v - K.cy) * (CAMERA_Z - h) / K.fy
        inside = (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
        heights[inside] = np.maximum(heights[inside], h)
    depth = (CAMERA_Z - heights).astype(np.float32)
    return Observation(np.zeros((K.height, K.width, 3), np.uint8), depth, K, _looking_down(), 0.0)


def _grasp_across_box(theta: float = 0.0, box_half: float = 0.02, height: float = 0.05) -> ImageGrasp:
    scale = K.fx / (CAMERA_Z - height)
    return ImageGrasp(u=K.cx, v=K.cy, theta=theta, width_px=2 * box_half * scale)


def test_grasp_across_a_box_converts_with_eq11_heights_and_stepped_depth():
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05)])
    conversion = image_to_world(_grasp_across_box(), observation, JAWS, floor_z=0.0)
    assert conversion.ok, conversion.reason
    grasp = conversion.grasp
    np.testing.assert_allclose(grasp.point, [0.0, 0.0, 0.05], atol=1e-3)
    assert grasp.width == pytest.approx(0.04, abs=1e-3)
    assert grasp.opening == pytest.approx(0.04 + JAWS.opening_margin, abs=1e-3)
    assert grasp.yaw == pytest.approx(0.0, abs=1e-6)
    # Free space beside the box: the TCP steps down the full 30 mm in 3 mm steps.
    assert grasp.depth == pytest.approx(0.05 - 0.03, abs=1e-6)
    assert conversion.heights["D_xy"] - conversion.heights["D_1"] >= 0.005


def test_arrow_angle_follows_the_image_convention():
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05)])
    # theta = pi/2 points to image up, which is world +y for a camera looking straight down.
    up = image_to_world(_grasp_across_box(math.pi / 2), observation, JAWS, 0.0).grasp
    assert up.yaw == pytest.approx(math.pi / 2, abs=1e-6)
    left = image_to_world(_grasp_across_box(math.pi), observation, JAWS, 0.0).grasp
    assert left.yaw == pytest.approx(math.pi, abs=1e-6)


def test_low_object_depth_stops_above_the_floor():
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.012)])
    grasp = image_to_world(_grasp_across_box(height=0.012), observation, JAWS, 0.0).grasp
    assert grasp.depth == pytest.approx(JAWS.reach_below_tcp + ConversionSettings().floor_margin_m, abs=1e-6)


def test_eq11_refuses_a_jaw_that_lands_on_a_neighbour():
    neighbour = (0.02, 0.08, -0.04, 0.04, 0.05)  # as tall as the target and touching its +x side
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), neighbour])
    conversion = image_to_world(_grasp_across_box(), observation, JAWS, 0.0)
    assert not conversion.ok and "eq. 11: jaw 1" in conversion.reason


def test_a_jaw_footprint_on_a_taller_neighbour_is_refused():
    neighbour = (0.035, 0.08, -0.04, 0.04, 0.10)  # leaves a gap at the jaw centre but fills its footprint
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), neighbour])
    conversion = image_to_world(_grasp_across_box(), observation, JAWS, 0.0)
    assert not conversion.ok and "footprint" in conversion.reason


def test_jaw_clearance_is_a_setting():
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), (0.02, 0.08, -0.04, 0.04, 0.047)])
    strict = image_to_world(_grasp_across_box(), observation, JAWS, 0.0, ConversionSettings(jaw_clearance_m=0.005))
    loose = image_to_world(_grasp_across_box(), observation, JAWS, 0.0, ConversionSettings(jaw_clearance_m=0.002))
    assert not strict.ok and "eq. 11" in strict.reason
    assert "eq. 11" not in loose.reason


@pytest.mark.parametrize(
    ("grasp", "reason"),
    [
        (ImageGrasp(float("nan"), 10, 0, 10), "not a number"),
        (ImageGrasp(500, 10, 0, 10), "outside"),
        (ImageGrasp(-1, 10, 0, 10), "outside"),
        (ImageGrasp(100, 80, 0, -3), "not positive"),
        (ImageGrasp(100, 80, 0, 400), "more than the gripper opens"),
    ],
)
def test_bad_grasps_are_refused_with_the_reason(grasp, reason):
    conversion = image_to_world(grasp, _scene([]), JAWS, 0.0)
    assert not conversion.ok and reason in conversion.reason


def test_the_vectorised_eq11_screen_refuses_exactly_what_eq11_refuses():
    """Thousands of random candidates over boxes, a 6 mm step (eq. 11's 5 mm margin, nearly) and
    missing depth: the screen passes every grasp that gets past eq. 11 one by one, and no other."""
    from harness.trials.conversion import eq11_screen

    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), (0.02, 0.09, 0.03, 0.07, 0.02),
                          (0.045, 0.065, 0.03, 0.07, 0.026), (-0.09, -0.04, 0.02, 0.06, 0.11)])
    observation.depth[10:30, 150:190] = 0.0  # no depth there
    rng = np.random.default_rng(0)

    def around(u, v, spread, widths, count):
        return [ImageGrasp(float(a), float(b), float(t), float(w)) for a, b, t, w in
                zip(rng.normal(u, spread, count), rng.normal(v, spread, count), rng.uniform(0, 2 * math.pi, count),
                    rng.uniform(*widths, count), strict=True)]

    scale = K.fx / (CAMERA_Z - 0.026)
    grasps = (around(K.cx, K.cy, 80, (-5, 120), 3000) + around(K.cx, K.cy, 4, (20, 70), 1000)
              + around(K.cx + 0.055 * scale, K.cy - 0.05 * scale, 2, (6, 16), 1000)
              + [ImageGrasp(math.nan, 50.0, 0.0, 20.0), ImageGrasp(K.cx, K.cy, math.inf, 20.0)])
    screen = eq11_screen(grasps, observation, floor_z=0.0)
    conversions = [image_to_world(g, observation, JAWS, floor_z=0.0) for g in grasps]
    after_eq11 = ("a jaw's footprint", "the pads would not reach")
    past_eq11 = np.array([c.ok or c.reason.startswith(after_eq11) for c in conversions])
    refused_by_eq11 = np.array(["eq. 11" in c.reason for c in conversions])
    assert not (past_eq11 & ~screen).any()
    assert not (refused_by_eq11 & screen).any()
    margins = [c.heights["D_xy"] - max(c.heights["D_1"], c.heights["D_2"])
               for c, p in zip(conversions, past_eq11, strict=True) if p]
    assert sum(c.ok for c in conversions) > 50 and refused_by_eq11.sum() > 500
    assert min(margins) < 0.0065  # some pass eq. 11 by little more than its 5 mm
    # Told the hand, it also reads the opening and a few samples of each jaw's footprint, as given or not
    sized = [replace(g, jaw_sizes_px=(4.0, 30.0)) if k % 2 else g for k, g in enumerate(grasps)]
    with_jaws = eq11_screen(sized, observation, floor_z=0.0, jaws=JAWS)
    converted = np.array([image_to_world(g, observation, JAWS, floor_z=0.0).ok for g in sized])
    blocked = np.array([image_to_world(g, observation, JAWS, floor_z=0.0).reason.startswith(after_eq11[0])
                        for g in sized])
    assert not (converted & ~with_jaws).any() and not (with_jaws & ~screen).any()
    assert (blocked & ~with_jaws).sum() > 0.5 * blocked.sum()  # most blocked footprints never convert one by one


@pytest.mark.parametrize("seed", range(6))
def test_selection_screens_in_rank_order_and_chooses_as_converting_every_candidate_would(seed):
    """The executed grasp is the best-ranked one above the threshold that converts, and the refusals
    explained are the first ten, whether the screen is asked for a few candidates or for all."""
    from harness.trials.conversion import Conversion
    from harness.trials.trial import select_grasp

    rng = np.random.default_rng(seed)
    count = int(rng.integers(1, 3000))
    world = WorldGrasp(np.zeros(3), 0.0, 0.05, 0.0)
    confidence = rng.uniform(0, 1, count)
    confidence[rng.random(count) < 0.01] = math.nan
    converts = rng.random(count) < [0.0, 0.001, 0.02, 0.3, 0.0, 1.0][seed]
    candidates = [ImageGrasp(float(i), 0.0, 0.0, 10.0, confidence=float(c)) for i, c in enumerate(confidence)]

    def convert(grasp):
        i = int(grasp.u)
        return Conversion(world if converts[i] else None, "" if converts[i] else f"refused {i}")

    asked: list[int] = []

    def screen(batch):
        asked.extend(int(g.u) for g in batch)
        return np.array([converts[int(g.u)] or rng.random() < 0.3 for g in batch])  # sure refusals only

    index, conversion, rejections = select_grasp(candidates, convert, 0.5, screen=screen)
    ranked = [i for i in np.argsort(-confidence, kind="stable") if confidence[i] > 0.5]
    expected = next((i for i in ranked if converts[i]), None)
    assert index == expected and (conversion is not None) == (expected is not None)
    before = ranked if expected is None else ranked[:ranked.index(expected)]
    refused = [f"#{i}: refused {i}" for i in before][:10]
    assert rejections[:len(refused)] == refused
    if expected is None:
        below = [int(i) for i in np.argsort(-confidence, kind="stable") if not confidence[i] > 0.5]
        assert [int(r[1:r.index(":")]) for r in rejections[len(refused):]] == below[:10 - len(refused)]
    else:
        assert len(rejections) == len(refused)
        assert len(asked) == len(set(asked)) and set(asked) <= set(ranked[10:])
        assert ranked.index(expected) < 10 or expected in asked
        assert ranked.index(expected) >= 74 or len(asked) <= 64


@pytest.mark.parametrize("angle", [0.0, 0.4, 1.1, math.pi / 2])
def test_a_jaw_footprint_sees_any_2_by_2_pixel_patch_inside_it_and_nothing_beyond(angle):
    from harness.trials.conversion import _footprint_top

    observation = _scene([])
    axis = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-axis[1], axis[0]])
    centre, along, across = np.array([100.3, 80.6]), 12.0, 5.0
    rng = np.random.default_rng(int(angle * 10))
    for _ in range(20):
        heights = np.zeros((K.height, K.width))
        s, t = rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1)  # the whole patch inside the footprint
        col, row = np.floor(centre + s * along * axis + t * across * normal).astype(int)
        heights[row:row + 2, col:col + 2] = 0.03
        assert _footprint_top(observation, heights, centre, axis, along, across) == 0.03
        heights[:] = 0.0
        beyond = np.rint(centre + 0.5 * along * axis + (across / 2 + 3.5) * normal).astype(int)
        heights[beyond[1] - 1:beyond[1] + 1, beyond[0] - 1:beyond[0] + 1] = 0.03
        assert _footprint_top(observation, heights, centre, axis, along, across) == 0.0
    off_image = np.array([2.0, 80.0])  # its far end reaches past the image's left edge
    assert _footprint_top(observation, np.zeros((K.height, K.width)), off_image, np.array([1.0, 0.0]), 12.0, 5.0) \
        == math.inf


def test_a_privileged_policy_is_told_how_far_below_its_point_each_grasp_comes_down():
    from harness.trials.conversion import eq11_screen
    from harness.trials.rehearsal import descent_for

    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05)])
    blocked = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), (0.035, 0.08, -0.04, 0.04, 0.10)])
    for view, executed in ((observation, True), (blocked, False)):
        descent = descent_for(lambda g, v=view: image_to_world(g, v, JAWS, 0.0),
                              lambda gs, v=view: eq11_screen(list(gs), v, 0.0))
        grasp = _grasp_across_box()
        below = descent([grasp, replace(grasp, width_px=-1.0)])
        conversion = image_to_world(grasp, view, JAWS, 0.0)
        assert conversion.ok == executed and math.isnan(below[1])
        if executed:
            assert conversion.grasp is not None and below[0] == conversion.grasp.point[2] - conversion.grasp.depth > 0
        else:
            assert math.isnan(below[0])


def test_a_descent_that_something_stops_is_shallow_and_one_the_floor_stops_is_not():
    """A jaw that lands on a low neighbour stops the hand 6 mm below the surface: shallow within two
    depth steps, not within one. A low object's grasp, which the floor stops above its surface, is
    not shallow at all: its pads reach as low as any grasp of it could."""
    observation = _scene([(-0.02, 0.02, -0.02, 0.02, 0.05), (0.022, 0.06, -0.04, 0.04, 0.025)])
    stopped = image_to_world(_grasp_across_box(), observation, JAWS, 0.0)
    assert stopped.ok, stopped.reason
    assert stopped.grasp.point[2] - stopped.grasp.depth == pytest.approx(0.006, abs=1e-6)
    assert stopped.unobstructed_depth == pytest.approx(0.05 - 0.03, abs=1e-6)
    assert not stopped.shallow(0.0035) and stopped.shallow(0.0065) and stopped.shallow(0.0305)
    free = image_to_world(_grasp_across_box(), _scene([(-0.02, 0.02, -0.02, 0.02, 0.05)]), JAWS, 0.0)
    assert not free.shallow(0.0305)
    low = image_to_world(_grasp_across_box(height=0.012), _scene([(-0.02, 0.02, -0.02, 0.02, 0.012)]), JAWS, 0.0)
    assert low.ok and low.grasp.depth > low.grasp.point[2] and not low.shallow(0.0305)


def test_a_policy_that_defers_ten_steps_waits_for_a_grasp_that_nothing_stops():
    """With ``deeper`` 10 the 18 mm descent (a jaw on the object's own narrow end) waits for the
    unobstructed 30 mm one behind it; with 1 it does not."""
    from harness.trials.conversion import Conversion
    from harness.trials.trial import select_grasp

    surface = 0.065
    depths = [surface - 0.018, surface - 0.030]
    candidates = [ImageGrasp(float(i), 0.0, 0.0, 10.0, confidence=0.9 - 0.1 * i) for i in range(2)]

    def convert(grasp):
        point = np.array([0.0, 0.0, surface])
        return Conversion(WorldGrasp(point, 0.0, 0.11, depths[int(grasp.u)]), "", {}, surface - 0.030)

    assert select_grasp(candidates, convert, 0.5, shallow_m=0.0035)[0] == 0
    assert select_grasp(candidates, convert, 0.5, shallow_m=10 * 0.003 + 0.0005)[0] == 1


def test_a_shallow_grasp_is_executed_only_where_no_later_candidate_comes_down_deeper():
    """A grasp whose hand something stops within a depth step of the surface pinches only the object's
    top: with ``shallow_m`` the selection looks on for a deeper one, and takes the first shallow one only
    where none converts (the rest as paper A's eq. 11 alone would choose)."""
    from harness.trials.conversion import Conversion
    from harness.trials.trial import select_grasp

    surface = 0.10
    depths = {0: surface - 0.003, 1: None, 2: surface, 3: surface - 0.012, 4: surface - 0.030}
    candidates = [ImageGrasp(float(i), 0.0, 0.0, 10.0, confidence=0.9 - 0.1 * i) for i in depths]

    def convert(grasp):
        depth = depths[int(grasp.u)]
        return Conversion(None if depth is None else WorldGrasp(np.array([0.0, 0.0, surface]), 0.0, 0.05, depth),
                          "refused" if depth is None else "")

    assert select_grasp(candidates, convert, 0.5)[0] == 0  # eq. 11 alone: the first that converts
    index, _, rejections = select_grasp(candidates, convert, 0.5, shallow_m=0.0035)
    assert index == 3 and rejections == ["#1: refused"]  # 3 mm and 0 mm down are shallow; 12 mm is not
    assert select_grasp(candidates[:3], convert, 0.5, shallow_m=0.0035)[0] == 0  # none deeper: the first shallow
    assert select_grasp(candidates[:3], convert, 0.5, shallow_m=0.0035, screen=lambda batch: np.ones(len(batch),
                                                                                                     bool))[0] == 0
