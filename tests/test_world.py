"""The world factory builds, for a seed, exactly the scene the hand-wired pieces built."""

from __future__ import annotations

import numpy as np
import pytest

from harness.sim.camera import OverheadCamera
from harness.sim.execution import Executor
from harness.sim.grippers import make_gripper
from harness.sim.scene import Scene, sample_objects, sample_specs
from harness.sim.world import build_world

pytestmark = pytest.mark.slow


def _by_hand(seed: int, gripper: str | None) -> Scene:
    """How every caller built a world before the factory: sample, compile with the hand, drop."""
    rng = np.random.default_rng(seed)
    scene = Scene(sample_objects("known", 3, rng), gripper=make_gripper(gripper) if gripper else None)
    scene.drop(rng)
    return scene


@pytest.mark.parametrize("gripper", [None, "three-finger"])
def test_the_factory_builds_the_same_scene_as_the_hand_built_one_for_a_seed(gripper):
    before = _by_hand(5, gripper)
    rng = np.random.default_rng(5)
    with build_world(sample_specs("known", 3, rng), gripper, rng=rng) as world:
        scene = world.scene
        assert [o.name for o in scene.objects] == [o.name for o in before.objects]
        assert scene.model.nq == before.model.nq and scene.model.ngeom == before.model.ngeom
        np.testing.assert_array_equal(scene.data.qpos, before.data.qpos)
        np.testing.assert_array_equal(scene.data.qvel, before.data.qvel)
        assert world.settle_seconds == pytest.approx(scene.time)
        camera = OverheadCamera(before)
        try:
            np.testing.assert_array_equal(world.camera.depth(), camera.depth())
        finally:
            camera.close()
        if gripper is None:
            assert world.gripper is None and world.executor is None
        else:
            assert isinstance(world.executor, Executor) and world.executor.gripper is world.gripper
            assert world.gripper is scene.gripper


def test_the_factory_leaves_the_generator_where_hand_building_left_it():
    by_hand, factory = np.random.default_rng(9), np.random.default_rng(9)
    Scene(sample_objects("known", 2, by_hand)).drop(by_hand)
    build_world(sample_specs("known", 2, factory), rng=factory).close()
    assert by_hand.bit_generator.state == factory.bit_generator.state


def test_without_a_generator_nothing_is_dropped_and_no_renderer_is_opened_until_asked():
    world = build_world(sample_specs("known", 2, np.random.default_rng(0)), "parallel", depth_noise=True)
    assert world.settle_seconds is None and world._camera is None
    assert not any(state.in_bin for state in world.scene.states())  # on the shelf
    assert world.camera.noise is not None and world.camera is world.camera
    world.close()
    world.close()  # closing twice is harmless
    assert world._camera is None
