"""Pure camera geometry, checked against independent hand computations."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import (
    CameraIntrinsics,
    Observation,
    depth_to_camera_points,
    invert_transform,
    pixel_to_camera_point,
    project_camera_points,
    world_heights,
    world_to_pixel,
)


def test_intrinsics_default_to_a_d435i_colour_stream():
    k = CameraIntrinsics()
    assert (k.width, k.height) == (640, 480)
    assert k.cx == pytest.approx(319.5) and k.cy == pytest.approx(239.5)
    assert k.fovy_degrees == pytest.approx(42.6, abs=0.1)


def test_invalid_intrinsics_are_refused():
    with pytest.raises(ValueError):
        CameraIntrinsics(width=0)


def test_point_on_the_optical_axis_projects_to_the_principal_point():
    k = CameraIntrinsics()
    np.testing.assert_allclose(project_camera_points([0.0, 0.0, 0.7], k), [k.cx, k.cy])


def test_projection_by_hand():
    k = CameraIntrinsics(width=100, height=80, fx=50.0, fy=50.0)
    # 0.1 m right and 0.05 m down at 0.5 m: 50 * 0.2 = 10 px right, 50 * 0.1 = 5 px down.
    np.testing.assert_allclose(project_camera_points([0.1, 0.05, 0.5], k), [k.cx + 10, k.cy + 5])


def test_back_projection_inverts_projection():
    k = CameraIntrinsics()
    rng = np.random.default_rng(1)
    depth = rng.uniform(0.3, 1.0, (k.height, k.width))
    points = depth_to_camera_points(depth, k)
    v, u = np.mgrid[0 : k.height, 0 : k.width]
    np.testing.assert_allclose(project_camera_points(points, k), np.stack([u, v], -1), atol=1e-9)
    np.testing.assert_allclose(points[..., 2], depth)
    np.testing.assert_allclose(pixel_to_camera_point(10, 20, 0.5, k), points[20, 10] * 0.5 / depth[20, 10])


def test_world_points_through_a_pose_and_back():
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down
    pose[:3, 3] = [0.1, 0.0, 0.8]
    np.testing.assert_allclose(invert_transform(pose) @ pose, np.eye(4), atol=1e-12)
    k = CameraIntrinsics()
    pixel = world_to_pixel(np.array([0.1, 0.0, 0.0]), k, pose)
    np.testing.assert_allclose(pixel, [k.cx, k.cy])
    depth = np.full((k.height, k.width), 0.8, np.float32)
    cloud = Observation(np.zeros((k.height, k.width, 3), np.uint8), depth, k, pose, 0.0).point_cloud()
    np.testing.assert_allclose(cloud[..., 2], 0.0, atol=1e-6)
    with pytest.raises(ValueError):
        Observation(np.zeros((1, 1, 3), np.uint8), depth, k, pose, 0.0).point_cloud("robot")


def test_world_heights_are_the_cloud_heights_for_a_tilted_camera():
    from scipy.spatial.transform import Rotation

    k = CameraIntrinsics(width=64, height=48, fx=60.0, fy=55.0)
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_euler("xyz", [170, 12, 35], degrees=True).as_matrix()
    pose[:3, 3] = [0.3, -0.2, 0.9]
    depth = np.random.default_rng(0).uniform(0.4, 1.2, (k.height, k.width)).astype(np.float32)
    cloud = Observation(np.zeros((k.height, k.width, 3), np.uint8), depth, k, pose, 0.0).point_cloud()
    np.testing.assert_allclose(world_heights(depth, k, pose), cloud[..., 2], atol=1e-9)
