"""The harness remembers failed grasps in each object's frame, for privileged policies."""

from __future__ import annotations

import math

import numpy as np
import pytest

from harness.contract import WorldGrasp
from harness.trials.failures import FailureMemory


def _turned(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def test_a_failed_grasp_moves_and_turns_with_its_object():
    memory = FailureMemory()
    planned = (np.array([0.1, 0.0, 0.02]), _turned(0.0))
    memory.remember(3, WorldGrasp(np.array([0.12, 0.0, 0.05]), yaw=0.0, opening=0.08, depth=0.03), "dropped", planned)
    # Pushed 5 cm along y and turned a quarter turn about z.
    now = {3: (np.array([0.1, 0.05, 0.02]), _turned(math.pi / 2))}
    (failure,) = memory.in_world(now)
    assert failure.object == 3 and failure.outcome == "dropped"
    assert failure.point == pytest.approx([0.1, 0.07, 0.05])
    assert failure.axis == pytest.approx([0.0, 1.0, 0.0])
    assert memory.in_world({}) == ()  # an object out of the workspace is not in view


def test_an_object_placed_again_is_forgotten_and_the_memory_survives_a_checkpoint():
    memory = FailureMemory()
    pose = (np.zeros(3), _turned(0.3))
    for index in (1, 2, 2):
        memory.remember(index, WorldGrasp(np.array([0.01, 0.02, 0.03]), yaw=1.0, opening=0.08, depth=0.0), "pushed",
                        pose)
    copy = FailureMemory()
    copy.load(memory.state())
    poses = {1: pose, 2: pose}
    assert [(f.object, f.point.tolist(), f.axis.tolist()) for f in copy.in_world(poses)] == \
        [(f.object, f.point.tolist(), f.axis.tolist()) for f in memory.in_world(poses)]
    memory.forget({2})
    assert [f.object for f in memory.in_world(poses)] == [1]
