"""Scenes built from the shipped objects: determinism, settling, and what the camera sees."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import ObjectSetError, world_to_pixel
from harness.sim.camera import DepthNoise, OverheadCamera
from harness.sim.scene import Scene, sample_objects


def _dropped(seed: int, count: int = 3, set_name: str = "known") -> Scene:
    rng = np.random.default_rng(seed)
    scene = Scene(sample_objects(set_name, count, rng))
    scene.drop(rng)
    return scene


def _poses(scene: Scene) -> np.ndarray:
    return np.array([np.concatenate([s.position, s.quaternion]) for s in scene.states()])


@pytest.mark.slow
def test_same_seed_gives_the_same_scene_and_other_seeds_differ():
    a, b, c = _dropped(7), _dropped(7), _dropped(8)
    assert [s.name for s in a.states()] == [s.name for s in b.states()]
    np.testing.assert_array_equal(_poses(a), _poses(b))
    assert _poses(a).shape != _poses(c).shape or not np.allclose(_poses(a), _poses(c))


@pytest.mark.slow
def test_seed_zero_is_a_seed_like_any_other():
    np.testing.assert_array_equal(_poses(_dropped(0)), _poses(_dropped(0)))


@pytest.mark.slow
def test_after_settling_every_object_is_in_the_bin_and_at_rest():
    scene = _dropped(3, count=10)
    assert all(state.in_bin for state in scene.states())
    speed, spin = scene.object_speeds()
    assert (speed < 0.02).all() and (spin < 0.5).all()


def test_more_objects_than_the_set_has_is_refused():
    with pytest.raises(ObjectSetError, match="5 objects; cannot place 6"):
        sample_objects("adversarial", 6, np.random.default_rng(0))
    with pytest.raises(ObjectSetError, match="at least one"):
        sample_objects("known", 0, np.random.default_rng(0))


@pytest.fixture(scope="module")
def lone_ball():
    """One tennis ball resting at a known spot off-centre in the bin."""
    from harness.sim import assets

    spec = next(s for s in assets.load_object_set("known").objects if s.name == "056_tennis_ball")
    scene = Scene([assets.load_object(spec)])
    radius = scene.objects[0].extents.max() / 2
    scene.set_object_pose(0, [0.08, -0.05, scene.arena.floor_z + radius], [1, 0, 0, 0])
    scene.settle()
    camera = OverheadCamera(scene)
    yield scene, camera, camera.observe(), radius
    camera.close()


def test_a_known_point_projects_to_the_expected_pixel_with_its_depth(lone_ball):
    scene, camera, observation, radius = lone_ball
    centre = scene.object_position(0)
    top = centre + np.array([0, 0, radius])
    # The ball's image is a disc around its projected centre; the depth under its top is the top's distance.
    uc, vc = world_to_pixel(centre, observation.intrinsics, observation.camera_pose)
    rows, cols = np.nonzero(camera.segmentation() == 0)
    assert cols.mean() == pytest.approx(uc, abs=1.5) and rows.mean() == pytest.approx(vc, abs=1.5)
    u, v = world_to_pixel(top, observation.intrinsics, observation.camera_pose)
    camera_z = observation.camera_pose[2, 3]
    assert observation.depth[round(v), round(u)] == pytest.approx(camera_z - top[2], abs=0.002)
    # World +x is image right and world +y is image up, as for a camera looking straight down.
    assert u > observation.intrinsics.cx and v > observation.intrinsics.cy


def test_point_cloud_of_the_bin_floor_is_flat(lone_ball):
    scene, camera, observation, _ = lone_ball
    segmentation = camera.segmentation()
    cloud = observation.point_cloud()
    half = scene.arena.bin_inner / 2 - 0.02
    floor = (np.abs(cloud[..., 0]) < half) & (np.abs(cloud[..., 1]) < half) & (segmentation < 0)
    assert floor.sum() > 10_000
    assert cloud[floor][:, 2] == pytest.approx(scene.arena.floor_z, abs=0.0015)
    assert np.ptp(cloud[floor][:, 2]) < 0.003


def test_observation_holds_only_what_a_policy_may_see(lone_ball):
    _, _, observation, _ = lone_ball
    assert observation.rgb.shape == (480, 640, 3) and observation.rgb.dtype == np.uint8
    assert observation.depth.shape == (480, 640) and observation.depth.dtype == np.float32
    assert not hasattr(observation, "segmentation")


def test_depth_noise_is_off_by_default_and_reproducible_when_on(lone_ball):
    scene, camera, observation, _ = lone_ball
    np.testing.assert_array_equal(camera.depth(), observation.depth)
    noisy_a = OverheadCamera(scene, DepthNoise(dropout=0.01), np.random.default_rng(5)).depth()
    noisy_b = OverheadCamera(scene, DepthNoise(dropout=0.01), np.random.default_rng(5)).depth()
    np.testing.assert_array_equal(noisy_a, noisy_b)
    assert 0.002 < np.mean(noisy_a == 0) < 0.02
    assert 0.0001 < np.abs(noisy_a - observation.depth)[noisy_a > 0].mean() < 0.01


def test_the_clean_depth_is_the_observed_render_before_its_noise(lone_ball):
    scene, camera, observation, _ = lone_ball
    seen, clean = camera.observe_with_clean_depth(rgb=False)
    assert clean is seen.depth  # no noise model: one array
    noisy_camera = OverheadCamera(scene, DepthNoise(), np.random.default_rng(5))
    seen, clean = noisy_camera.observe_with_clean_depth(rgb=False, rng=np.random.default_rng(7))
    np.testing.assert_array_equal(clean, observation.depth)
    np.testing.assert_array_equal(seen.depth, DepthNoise().apply(clean, np.random.default_rng(7)))
    assert not np.array_equal(seen.depth, clean)


@pytest.mark.slow
def test_the_segmentation_is_the_renderers_own_mapped_to_objects():
    """The camera reads segmentation colours itself; MuJoCo's segmentation mode, mapped from geoms to
    objects, gives the same image (the bin, the floor and the gripper -1), and the scene's render flags
    are left as they were."""
    import mujoco

    from harness.sim.world import build_world

    rng = np.random.default_rng(3)
    with build_world(sample_objects("known", 10, rng), "three-finger", rng=rng) as world:
        camera = world.camera
        flags = camera.renderer.scene.flags.copy()
        ours = camera.segmentation()
        renderer = camera.renderer
        renderer.update_scene(world.scene.data, camera=camera.camera_id)
        renderer.enable_segmentation_rendering()
        ids = renderer.render()
        renderer.disable_segmentation_rendering()
        is_geom = (ids[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)) & (ids[..., 0] >= 0)
        theirs = np.where(is_geom, world.scene.geom_object[np.maximum(ids[..., 0], 0)], -1)
        np.testing.assert_array_equal(ours, theirs)
        assert set(np.unique(ours)) == {-1, *range(10)}
        np.testing.assert_array_equal(camera.renderer.scene.flags, flags)
