"""Physical grasp attempts: outcomes are decided by physics, and the grippers hold."""

from __future__ import annotations

import numpy as np
import pytest

from harness.contract import HarnessError, WorldGrasp
from harness.sim import assets
from harness.sim.camera import OverheadCamera
from harness.sim.execution import Executor, Outcome
from harness.sim.grippers import GRIPPERS, make_gripper
from harness.sim.scene import Scene
from harness.trials.trial import grasp_once, run_trial
from policies.oracle import OraclePolicy


def _object(name: str) -> assets.ObjectAsset:
    return assets.load_object(assets.catalog()[name])


def _placed(names_and_xy: list[tuple[str, float, float]], gripper: str = "three-finger") -> Scene:
    """Objects set down upright at given spots and settled (no random drop)."""
    scene = Scene([_object(name) for name, _, _ in names_and_xy], gripper=make_gripper(gripper))
    for index, (_, x, y) in enumerate(names_and_xy):
        half_height = scene.objects[index].extents[2] / 2
        scene.set_object_pose(index, [x, y, scene.arena.floor_z + half_height + 0.002], [1, 0, 0, 0])
    scene.settle()
    return scene


def _top(scene: Scene, index: int) -> float:
    return float(scene.ground_truth().vertices[index][:, 2].max())


@pytest.mark.slow
def test_a_grasp_3_cm_beside_the_object_is_judged_empty():
    scene = _placed([("061_foam_brick", 0.0, 0.0)])
    gripper = scene.gripper
    extent_y = scene.objects[0].extents[1] / 2
    point = np.array([0.0, extent_y + 0.03 + 0.01, _top(scene, 0)])  # jaws close along x, 3 cm past the brick's side
    grasp = WorldGrasp(point, yaw=0.0, opening=0.06, depth=scene.arena.floor_z + gripper.reach_below_tcp(0.06) + 0.004)
    record = Executor(scene).attempt(grasp)
    assert record.outcome is Outcome.EMPTY
    assert record.transported == [] and record.held_after_close == []


@pytest.mark.slow
def test_a_rehearsal_goes_on_past_a_close_that_holds_nothing():
    """The fingers close on while the hand lifts and can still take the object (a rehearsal that gave up
    at the close once called a failure what the attempt made a success); with nothing after the lift
    either, it stops there, with the whole attempt's outcome."""
    scene = _placed([("061_foam_brick", 0.0, 0.0)])
    extent_y = scene.objects[0].extents[1] / 2
    point = np.array([0.0, extent_y + 0.03 + 0.01, _top(scene, 0)])
    grasp = WorldGrasp(point, yaw=0.0, opening=0.06,
                       depth=scene.arena.floor_z + scene.gripper.reach_below_tcp(0.06) + 0.004)
    start = scene.save_state()
    rehearsal = Executor(scene).attempt(grasp, stop_early=True)
    scene.restore_state(start)
    whole = Executor(scene).attempt(grasp)
    assert rehearsal.stopped_early == "lift" and "lift" in rehearsal.phase_seconds
    assert rehearsal.outcome is whole.outcome is Outcome.EMPTY


@pytest.mark.slow
def test_a_grasp_whose_jaw_comes_down_on_another_object_is_blocked():
    scene = _placed([("056_tennis_ball", 0.0, 0.0), ("077_rubiks_cube", 0.085, 0.0)])
    top = _top(scene, 0)
    grasp = WorldGrasp(np.array([0.0, 0.0, top]), yaw=0.0, opening=0.09, depth=top - 0.03)
    record = Executor(scene).attempt(grasp)
    assert record.outcome is Outcome.BLOCKED
    assert not record.reached_depth
    assert "077_rubiks_cube" in record.detail


@pytest.mark.slow
@pytest.mark.parametrize("gripper", sorted(GRIPPERS))
@pytest.mark.parametrize("name", ["011_banana", "025_mug", "073-a_lego_duplo"])
def test_the_oracle_transports_objects_to_the_receptacle(gripper, name):
    result, scene, _ = grasp_once("known", name, OraclePolicy(), gripper, seed=1)
    assert result.outcome == Outcome.SUCCESS.value, (result.detail, result.rejections[:3])
    assert result.attempt.transported == [name]
    index = 0
    x, y, _ = scene.object_position(index)
    rx, ry = scene.arena.receptacle_centre
    assert abs(x - rx) < scene.arena.receptacle_inner / 2 and abs(y - ry) < scene.arena.receptacle_inner / 2


@pytest.mark.slow
def test_a_held_object_does_not_creep_during_a_5_s_hold():
    result, _, _ = grasp_once("known", "055_baseball", OraclePolicy(), "three-finger", seed=2, hold_seconds=5.0)
    assert result.outcome == Outcome.SUCCESS.value
    assert result.attempt.hold_slip_m is not None and result.attempt.hold_slip_m < 0.005


@pytest.mark.slow
def test_physics_divergence_is_judged_invalid():
    scene = _placed([("056_tennis_ball", 0.0, 0.0)])
    ball_dof = scene.dof_adr[0]

    def poison(phase: str) -> None:
        if phase == "close":
            scene.data.qvel[ball_dof] = np.nan

    top = _top(scene, 0)
    record = Executor(scene, on_tick=poison).attempt(WorldGrasp(np.array([0.0, 0.0, top]), 0.0, 0.09, top - 0.03))
    assert record.outcome is Outcome.INVALID
    assert "non-finite" in record.detail or "mjWARN_BAD" in record.detail


@pytest.mark.slow
def test_the_oracle_goes_through_image_plane_conversion():
    scene = _placed([("013_apple", 0.05, -0.04)])
    result = run_trial(Executor(scene), OverheadCamera(scene), OraclePolicy(), target=0)
    assert result.candidate is not None and result.conversion is not None and result.conversion.ok
    assert {"D_xy", "D_1", "D_2", "grasp_depth"} <= set(result.conversion.heights)
    assert result.attempt.target == "013_apple"


@pytest.mark.slow
def test_both_grippers_report_their_jaws_and_openings():
    for name in GRIPPERS:
        gripper = make_gripper(name)
        Scene([], gripper=gripper)
        jaws = gripper.jaws()
        assert 0 < jaws.d1 <= jaws.d2 and 0.09 < jaws.max_opening < 0.14
        assert gripper.angle_for_opening(0.03) > gripper.angle_for_opening(0.08)
    with pytest.raises(HarnessError, match="available: parallel, three-finger"):
        make_gripper("robotiq")


@pytest.mark.slow
def test_the_hand_starts_its_descent_clear_of_a_tall_neighbour_and_carries_over_every_wall():
    """The approach starts just above what lies near the grasp point, not at a fixed height, so it must
    still start clear of a tall neighbour; and the shorter lift must still carry the object over the walls."""
    scene = _placed([("061_foam_brick", 0.0, 0.0), ("005_tomato_soup_can", 0.09, 0.0)])
    seen: dict[str, list] = {"first_descend_contacts": [], "carry_lowest": []}
    executor = Executor(scene)

    def watch(phase: str) -> None:
        if phase == "descend" and "descend_started" not in seen:
            seen["descend_started"] = True
            pairs = scene.data.contact.geom[:scene.data.ncon]
            hand = np.isin(pairs, scene.gripper.geom_ids).any(axis=1)
            seen["first_descend_contacts"] = pairs[hand].tolist()
        if phase == "carry":
            seen["carry_lowest"].append(float(scene.ground_truth().vertices[0][:, 2].min()))

    executor.on_tick = watch
    top = _top(scene, 0)
    record = executor.attempt(WorldGrasp(np.array([0.0, 0.0, top]), yaw=np.pi / 2, opening=0.095, depth=top - 0.025),
                              target=0)
    assert seen["first_descend_contacts"] == []
    assert record.outcome is Outcome.SUCCESS, record.detail
    assert "retreat" not in record.phase_seconds
    # Once over the receptacle it is carried, the brick's lowest point stays above the receptacle's walls.
    assert min(seen["carry_lowest"][-5:]) > scene.arena.receptacle_wall_height
    assert record.sim_seconds < 4.0


@pytest.mark.slow
def test_noslip_runs_only_while_the_hand_holds_what_it_grasped():
    scene = _placed([("061_foam_brick", 0.0, 0.0)])
    executor = Executor(scene)
    iterations: dict[str, set[int]] = {}
    executor.on_tick = lambda phase: iterations.setdefault(phase, set()).add(int(scene.model.opt.noslip_iterations))
    top = _top(scene, 0)
    record = executor.attempt(WorldGrasp(np.array([0.0, 0.0, top]), yaw=np.pi / 2, opening=0.095, depth=top - 0.025),
                              target=0)
    assert record.outcome is Outcome.SUCCESS, record.detail
    on = scene.options.noslip_iterations
    assert on > 0 and {phase: sorted(seen) for phase, seen in iterations.items()} == {
        "descend": [0], "close": [0], "lift": [on], "carry": [on], "lower": [on], "release": [0]}


@pytest.mark.slow
def test_stepping_on_from_a_restored_state_is_stepping_on_from_the_saved_moment():
    """Sleep is saved with the state: a restored pile sleeps as it did and moves to the last bit as the live one."""
    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world

    rng = np.random.default_rng(4)
    with build_world(sample_specs("known", 6, rng), "parallel", rng=rng) as world:
        scene = world.scene
        scene.step(300)
        asleep = int((scene.data.tree_asleep >= 0).sum())
        assert asleep > 0
        saved = scene.save_state()
        scene.step(200)
        live = scene.data.qpos.copy()
        scene.restore_state(saved)
        assert int((scene.data.tree_asleep >= 0).sum()) == asleep
        scene.step(200)
        assert np.array_equal(scene.data.qpos, live)


@pytest.mark.slow
def test_an_object_put_up_high_falls_even_if_it_was_about_to_fall_asleep():
    scene = _placed([("025_mug", 0.0, 0.0), ("011_banana", 0.1, 0.0)])
    tree = scene.model.body_treeid[scene.body_ids[1]]
    saved = scene.save_state()
    for wait in range(40):  # to the step where the banana's countdown has one step left
        scene.restore_state(saved)
        scene.step(wait)
        if scene.data.tree_asleep[tree] == -1:
            break
    else:
        pytest.skip("the banana never reached the last step of its countdown")
    scene.set_object_pose(1, [0.0, 0.1, 0.45], [1, 0, 0, 0])
    assert scene.settle()
    assert scene.object_position(1)[2] < 0.1
