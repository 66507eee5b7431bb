"""What a policy sees: RGB-D images, pinhole intrinsics and the camera pose; pure geometry.

Frames: the camera frame follows OpenCV (x right, y down, z forward along the optical
axis); ``camera_pose`` maps camera-frame points to the world (``world_from_camera``).
Depth is the distance along the optical axis, in metres, as RealSense cameras report it.
This module imports no simulator, so policies can depend on it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from harness.contract.grasps import ImageGrasp


@dataclass(frozen=True)
class CameraIntrinsics:
    """A pinhole camera with square pixels."""

    width: int = 640
    height: int = 480
    fx: float = 615.0
    """RealSense D435i colour stream at 640 x 480 (about 69 x 42 degrees field of view)."""
    fy: float = 615.0
    cx: float | None = None
    cy: float | None = None

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"camera intrinsics must be positive, got {self}")
        if self.cx is None:
            object.__setattr__(self, "cx", (self.width - 1) / 2)
        if self.cy is None:
            object.__setattr__(self, "cy", (self.height - 1) / 2)

    @property
    def matrix(self) -> np.ndarray:
        """The 3 x 3 matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def fovy_degrees(self) -> float:
        return math.degrees(2 * math.atan(self.height / 2 / self.fy))


@dataclass(frozen=True)
class Observation:
    """One RGB-D frame and everything needed to turn its pixels into world points."""

    rgb: np.ndarray
    """(H, W, 3) uint8."""
    depth: np.ndarray
    """(H, W) float32 metres along the optical axis."""
    intrinsics: CameraIntrinsics
    camera_pose: np.ndarray
    """(4, 4) world_from_camera, OpenCV camera axes."""
    timestamp: float
    """Simulated seconds when the frame was taken."""

    def point_cloud(self, frame: str = "world") -> np.ndarray:
        """(H, W, 3) points of every pixel, in the ``world`` or ``camera`` frame."""
        points = depth_to_camera_points(self.depth, self.intrinsics)
        if frame == "camera":
            return points
        if frame == "world":
            return transform_points(self.camera_pose, points)
        raise ValueError(f"frame must be 'world' or 'camera', got {frame!r}")


@dataclass(frozen=True)
class FailedGrasp:
    """A grasp that failed earlier in the set, on an object not placed again since: what was tried, on
    what, how it went and where the object's centre of mass was when it was tried (world frame)."""

    grasp: ImageGrasp
    object: str
    outcome: str
    centre_of_mass: tuple[float, float, float]
    in_object: tuple[float, ...] = ()
    """The grasp in the object's own frame as it was tried: the grasp point from the centre of mass, then
    the arrow's direction (six numbers; empty where the grasp was not converted). With the object's pose
    now it says where the same grasp lies after the object has moved: a clamp pushed away by a grasp on
    its handle's tip is pushed again by the same grasp where it now lies."""


@dataclass(frozen=True)
class GroundTruth:
    """Simulator truth, for oracles and labels only: what a real robot's policy never sees."""

    names: tuple[str, ...]
    vertices: tuple[np.ndarray, ...]
    """Each object's visual mesh vertices in the world frame."""
    collision_vertices: tuple[np.ndarray, ...]
    """Each object's collision-hull vertices in the world frame: the shape physics uses."""
    centres_of_mass: np.ndarray
    floor_z: float
    target: int | None = None
    """The object a single-object trial is about, if any."""
    segmentation: np.ndarray | None = None
    """(H, W) index into :attr:`names` of the object seen at every pixel of the observation, -1 elsewhere."""
    heights: np.ndarray | None = None
    """(H, W) world height of the surface seen at every pixel, without the depth camera's noise."""
    screen: Callable[[Sequence[ImageGrasp]], np.ndarray] | None = None
    """The harness's own image-to-world conversion (eq. 11, jaw footprints, palm and hand parts) over
    candidates: True where a candidate would be executed if chosen."""
    descent: Callable[[Sequence[ImageGrasp]], np.ndarray] | None = None
    """The same conversion's grasp depth over candidates: how far below its grasp point's surface each
    candidate's TCP would come down, metres (NaN where it would not be executed). Where the hand is
    stopped by what lies around, the TCP stays above that surface and the pads pinch only the top
    of the object."""
    rehearse: Callable[..., Rehearsal] | None = None
    """``rehearse(candidate, stop_early=True)``: run the candidate's attempt in a copy of the current
    physics state and say how it went (stopping at the first sure sign of failure unless told not to); the
    real scene is untouched. The harness's code, handed to privileged policies only."""
    blocked: tuple[ImageGrasp, ...] = ()
    """The grasps of the attempts just before this one that were blocked on the way down, since anything
    last moved: the scene is as it was when they failed, so choosing one again repeats the failure."""
    failed: tuple[FailedGrasp, ...] = ()
    """The set's latest failed attempts on objects not placed again since, oldest first. Physics alone
    saw why they failed (a drop, a push), and an object that has barely moved since is likely to fail
    the same way again."""
    rotations: np.ndarray | None = None
    """(N, 3, 3) each object's orientation, world from its own frame (with :attr:`centres_of_mass`, its pose)."""


@dataclass(frozen=True)
class Rehearsal:
    """How a rehearsed grasp went, as :attr:`GroundTruth.rehearse` reports it."""

    outcome: str
    """An attempt outcome (``success``, ``blocked``, ``dropped``...) or ``refused`` (it does not convert)."""
    success: bool
    stopped_early: bool = False
    """The rehearsal stopped at the first sure sign of failure (a blocked descent, or the object not held
    between the jaws at the end of the lift or over the receptacle); the outcome is the failure it saw."""
    detail: str = ""
    sim_seconds: float = 0.0
    counted: bool = False
    """The step's protocol would count the attempt a success: a success, or several objects in one grasp
    where the protocol credits one of them (paper A)."""


def project_camera_points(points_camera: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Pixel coordinates (u right, v down) of camera-frame points, shape (..., 2)."""
    points_camera = np.asarray(points_camera, dtype=float)
    z = points_camera[..., 2]
    u = intrinsics.fx * points_camera[..., 0] / z + intrinsics.cx
    v = intrinsics.fy * points_camera[..., 1] / z + intrinsics.cy
    return np.stack([u, v], axis=-1)


def depth_to_camera_points(depth: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
    """Back-project a depth image into (H, W, 3) camera-frame points."""
    height, width = depth.shape
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    z = depth.astype(np.float64)
    x = (u - intrinsics.cx) * z / intrinsics.fx
    y = (v - intrinsics.cy) * z / intrinsics.fy
    return np.stack([x, y, z], axis=-1)


def world_heights(depth: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: np.ndarray) -> np.ndarray:
    """World z of the point seen at every pixel: the z row of :func:`transform_points` applied to
    :func:`depth_to_camera_points`, factored as depth times a per-pixel ray slope (no full cloud)."""
    return depth * _ray_slopes(intrinsics, depth.shape, tuple(camera_pose[2, :3].tolist())) + camera_pose[2, 3]


@functools.lru_cache(maxsize=8)
def _ray_slopes(intrinsics: CameraIntrinsics, shape: tuple[int, int], row: tuple[float, float, float]) -> np.ndarray:
    """World dz per metre of depth along each pixel's ray (one camera: computed once)."""
    height, width = shape
    cx, cy = cast(float, intrinsics.cx), cast(float, intrinsics.cy)  # set by CameraIntrinsics.__post_init__
    slopes = (row[0] * (np.arange(width) - cx) / intrinsics.fx)[None, :] \
        + (row[1] * (np.arange(height) - cy) / intrinsics.fy)[:, None] + row[2]
    slopes.flags.writeable = False
    return slopes


def pixel_to_camera_point(u: float, v: float, depth_m: float, intrinsics: CameraIntrinsics) -> np.ndarray:
    """The camera-frame point seen at pixel (u, v) at the given depth."""
    cx, cy = cast(float, intrinsics.cx), cast(float, intrinsics.cy)  # set by CameraIntrinsics.__post_init__
    return np.array([(u - cx) * depth_m / intrinsics.fx, (v - cy) * depth_m / intrinsics.fy, depth_m])


def transform_points(transform: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4 x 4 rigid transform to points of shape (..., 3)."""
    return np.asarray(points) @ transform[:3, :3].T + transform[:3, 3]


def invert_transform(transform: np.ndarray) -> np.ndarray:
    rotation, translation = transform[:3, :3], transform[:3, 3]
    inverse = np.eye(4)
    inverse[:3, :3] = rotation.T
    inverse[:3, 3] = -rotation.T @ translation
    return inverse


def world_to_pixel(points_world: np.ndarray, intrinsics: CameraIntrinsics, camera_pose: np.ndarray) -> np.ndarray:
    """Pixel coordinates of world points seen by a camera at ``camera_pose``."""
    return project_camera_points(transform_points(invert_transform(camera_pose), points_world), intrinsics)


def surface_heights(observation: Observation) -> np.ndarray:
    """World height of the surface seen at every pixel (NaN where depth is missing)."""
    heights = world_heights(observation.depth, observation.intrinsics, observation.camera_pose)
    heights[~(observation.depth > 0)] = np.nan
    return heights
