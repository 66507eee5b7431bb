"""The grasps that failed on each object of a set, for privileged policies.

Paper A's rule (five failures in a row, then the objects are placed again) lets a deterministic
policy repeat one failed grasp five times. A privileged policy is told what failed, so that its
figure is what the harness lets a policy reach, not the rule's. Each grasp is kept in its object's
own frame, so that it moves with the object when the attempt pushed or dropped it, and is forgotten
when the object is grasped or placed again.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from harness.contract import FailedGrasp, WorldGrasp


def _rotation(quaternion: np.ndarray) -> np.ndarray:
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quaternion, float))
    return matrix.reshape(3, 3)


Pose = tuple[np.ndarray, np.ndarray]
"""An object's position and quaternion (w, x, y, z), as :class:`harness.sim.scene.Scene` gives them."""


@dataclass(frozen=True)
class _Remembered:
    index: int
    """The object's index in the scene."""
    point: np.ndarray
    axis: np.ndarray
    """In the object's frame."""
    outcome: str


class FailureMemory:
    """Failed grasps per object, in each object's frame."""

    def __init__(self) -> None:
        self._entries: list[_Remembered] = []

    def __len__(self) -> int:
        return len(self._entries)

    def remember(self, index: int, grasp: WorldGrasp, outcome: str, pose: Pose) -> None:
        """A grasp on object ``index`` failed; ``pose`` is where the object was when it was planned."""
        position, quaternion = pose
        rotation = _rotation(quaternion)
        axis = np.array([np.cos(grasp.yaw), np.sin(grasp.yaw), 0.0])
        self._entries.append(_Remembered(int(index), rotation.T @ (np.asarray(grasp.point, float) - position),
                                         rotation.T @ axis, str(outcome)))

    def forget(self, indices: set[int]) -> None:
        self._entries = [entry for entry in self._entries if entry.index not in indices]

    def in_world(self, poses: dict[int, Pose]) -> tuple[FailedGrasp, ...]:
        """The remembered grasps where they lie now, for the objects in ``poses`` (scene indices)."""
        failures = []
        for entry in self._entries:
            if entry.index not in poses:
                continue
            position, quaternion = poses[entry.index]
            rotation = _rotation(quaternion)
            failures.append(FailedGrasp(entry.index, position + rotation @ entry.point, rotation @ entry.axis,
                                        entry.outcome))
        return tuple(failures)

    def state(self) -> list[list]:
        """What a checkpoint keeps (JSON)."""
        return [[e.index, e.point.tolist(), e.axis.tolist(), e.outcome] for e in self._entries]

    def load(self, state: list[list]) -> None:
        self._entries = [_Remembered(int(i), np.array(p, float), np.array(a, float), str(o)) for i, p, a, o in state]
