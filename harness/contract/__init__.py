"""The policy-facing contract: what a grasp policy receives and returns, importable without
MuJoCo, dm_control or torch. A policy in another package needs nothing else of the harness."""

from harness.contract.errors import (
    AssetError,
    HarnessError,
    ObjectSetError,
    PolicyError,
    RenderingError,
    SceneError,
)
from harness.contract.grasps import ANGLE_BINS, HandPart, ImageGrasp, JawGeometry, WorldGrasp
from harness.contract.observation import (
    CameraIntrinsics,
    FailedGrasp,
    GroundTruth,
    Observation,
    Rehearsal,
    depth_to_camera_points,
    invert_transform,
    pixel_to_camera_point,
    project_camera_points,
    surface_heights,
    transform_points,
    world_heights,
    world_to_pixel,
)
from harness.contract.policy import Policy, Provenance

__all__ = [
    "ANGLE_BINS",
    "AssetError",
    "CameraIntrinsics",
    "FailedGrasp",
    "GroundTruth",
    "HandPart",
    "HarnessError",
    "ImageGrasp",
    "JawGeometry",
    "ObjectSetError",
    "Observation",
    "Policy",
    "PolicyError",
    "Provenance",
    "Rehearsal",
    "RenderingError",
    "SceneError",
    "WorldGrasp",
    "depth_to_camera_points",
    "invert_transform",
    "pixel_to_camera_point",
    "project_camera_points",
    "surface_heights",
    "transform_points",
    "world_heights",
    "world_to_pixel",
]
