"""Grasp representations: conversions round-trip and angles behave (property-style, seeded)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PIL import Image

from policies.representations import OAR, Rectangle, Triangle

RNG = np.random.default_rng(7)
CASES = [(RNG.uniform(0, 640), RNG.uniform(0, 480), RNG.uniform(5, 120), RNG.uniform(-10, 10)) for _ in range(200)]


@pytest.mark.parametrize(("x", "y", "w", "theta"), CASES[:50])
def test_oar_round_trips_and_wraps_theta_into_0_2pi(x, y, w, theta):
    oar = OAR(x, y, w, 10.0, 30.0, theta, 0.8)
    assert 0 <= oar.theta < 2 * math.pi
    back = OAR.from_image_grasp(oar.to_image_grasp(), 0, 0)
    assert back == oar


@pytest.mark.parametrize(("x", "y", "w", "theta"), CASES[50:100])
def test_oar_single_finger_side_follows_theta(x, y, w, theta):
    oar = OAR(x, y, w, 10.0, 30.0, theta)
    arrow = oar.d1_jaw - np.array([x, y])
    # Image up is -v: the arrow's image angle is atan2(-dv, du).
    assert math.atan2(-arrow[1], arrow[0]) % (2 * math.pi) == pytest.approx(oar.theta % (2 * math.pi), abs=1e-9)
    flipped = OAR(x, y, w, 10.0, 30.0, theta + math.pi)
    np.testing.assert_allclose(flipped.d1_jaw, oar.d2_jaw, atol=1e-9)


@pytest.mark.parametrize(("x", "y", "w", "theta"), CASES[100:150])
def test_triangle_round_trips_through_the_image_grasp(x, y, w, theta):
    triangle = Triangle(x, y, w, theta, 40.0, 0.7)
    grasp = triangle.to_image_grasp(d1=12.0)
    assert grasp.jaw_sizes_px == (12.0, 40.0)
    back = Triangle.from_image_grasp(grasp, 40.0)
    assert back.x == pytest.approx(x) and back.y == pytest.approx(y) and back.theta == pytest.approx(triangle.theta)
    # The single finger (apex) is where the image grasp's arrow points.
    tip = np.array([grasp.u, grasp.v]) + grasp.width_px / 2 * np.array([math.cos(grasp.theta), -math.sin(grasp.theta)])
    np.testing.assert_allclose(tip, triangle.apex, atol=1e-9)


@pytest.mark.parametrize(("x", "y", "w", "theta"), CASES[150:200])
def test_a_rectangle_and_its_half_turn_are_the_same_grasp(x, y, w, theta):
    a, b = Rectangle(x, y, w, 20.0, theta), Rectangle(x, y, w, 20.0, theta + math.pi)
    assert 0 <= a.theta < math.pi
    angle_gap = abs(a.theta - b.theta) % math.pi
    assert min(angle_gap, math.pi - angle_gap) < 1e-9
    np.testing.assert_allclose(np.sort(a.corners(), axis=0), np.sort(b.corners(), axis=0), atol=1e-6)
    corners = a.corners()
    assert np.linalg.norm(corners[0] - corners[3]) == pytest.approx(w)
    assert np.linalg.norm(corners[0] - corners[1]) == pytest.approx(20.0)


def test_each_representation_draws_itself():
    for grasp in (OAR(100, 80, 40, 10, 30, 0.5), Triangle(100, 80, 40, 0.5, 30), Rectangle(100, 80, 40, 15, 0.5)):
        image = grasp.draw(Image.new("RGB", (200, 160)))
        assert np.asarray(image).any()
