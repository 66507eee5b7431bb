"""The oracle: grasps chosen from ground truth, to prove that execution works.

For each object (the trial's target, else highest first) it looks at the part of the mesh
that the descending fingers pass (everything above the pads' lowest point at the grasp depth
the harness will choose), and grasps across its narrowest direction, through the centre of
mass. The candidates go through the same image-plane conversion as any policy's.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation, Policy, PolicyError, world_to_pixel


class OraclePolicy(Policy):
    name = "oracle"
    needs_ground_truth = True
    inputs = "ground truth (meshes and poses)"

    def __init__(self, angle_step_deg: float = 5.0, max_descent: float = 0.03, per_object: int = 36) -> None:
        self.angles = np.deg2rad(np.arange(0.0, 180.0, angle_step_deg))
        self.max_descent = max_descent
        self.per_object = per_object

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        if ground_truth is None:
            raise PolicyError("the oracle needs ground truth; the harness passes it to policies that declare "
                              "needs_ground_truth")
        order = ([ground_truth.target] if ground_truth.target is not None
                 else list(np.argsort([-v[:, 2].max() for v in ground_truth.collision_vertices])))
        candidates: list[ImageGrasp] = []
        for rank, index in enumerate(order):
            for grasp in self._object_grasps(observation, jaws, ground_truth, int(index)):
                candidates.append(ImageGrasp(grasp.u, grasp.v, grasp.theta, grasp.width_px,
                                             confidence=max(0.51, 1.0 - 0.02 * rank - 0.001 * len(candidates))))
        return candidates

    def _object_grasps(self, observation: Observation, jaws: JawGeometry, truth: GroundTruth,
                       index: int) -> list[ImageGrasp]:
        vertices = truth.collision_vertices[index]  # the shape the fingers will actually meet
        top = float(vertices[:, 2].max())
        tcp_z = max(top - self.max_descent, truth.floor_z + jaws.reach_below_tcp + 0.003)
        # Everything above the pads' lowest point: the fingers come down past all of it.
        slab = vertices[vertices[:, 2] >= tcp_z - jaws.reach_below_tcp][:, :2]
        if len(slab) < 3:
            slab = vertices[:, :2]
        com = truth.centres_of_mass[index][:2]
        others = np.concatenate([v[:, :2] for i, v in enumerate(truth.collision_vertices) if i != index]
                                or [np.zeros((0, 2))])
        neighbours = cKDTree(others) if len(others) else None
        options = []
        for angle in self.angles:
            direction = np.array([math.cos(angle), math.sin(angle)])
            along = slab @ direction
            width = float(np.ptp(along))
            if width + jaws.opening_margin / 2 > jaws.max_opening:
                continue
            centre = com + direction * ((along.max() + along.min()) / 2 - com @ direction)
            options.append((width, angle, centre))
        options.sort(key=lambda option: option[0])
        grasps = []
        for width, angle, centre in options[: self.per_object]:
            for yaw in self._arrow_order(angle, centre, width, neighbours):
                grasps.append(self._to_image(observation, centre, yaw, width, top))
        return grasps

    @staticmethod
    def _arrow_order(angle: float, centre: np.ndarray, width: float, others: cKDTree | None) -> list[float]:
        """Both arrow directions, the one whose d2 jaw (the wider pair) has more room first."""
        def room(yaw: float) -> float:
            d2_jaw = centre - np.array([math.cos(yaw), math.sin(yaw)]) * width / 2
            return float(others.query(d2_jaw)[0]) if others is not None else math.inf
        yaws = [angle, angle + math.pi]
        return sorted(yaws, key=room, reverse=True)

    @staticmethod
    def _to_image(observation: Observation, centre: np.ndarray, yaw: float, width: float, top: float) -> ImageGrasp:
        direction = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        point = np.array([centre[0], centre[1], top])
        pixels = world_to_pixel(np.stack([point, point + direction * width / 2, point - direction * width / 2]),
                                observation.intrinsics, observation.camera_pose)
        du, dv = pixels[1] - pixels[2]
        return ImageGrasp(u=float(pixels[0, 0]), v=float(pixels[0, 1]),
                          theta=float(math.atan2(-dv, du) % (2 * math.pi)), width_px=float(math.hypot(du, dv)))
