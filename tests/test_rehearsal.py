"""Rehearsals: they leave the real scene as it was, and a rehearsed grasp plays out as the real one."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from harness.sim import assets
from harness.sim.world import build_world
from harness.trials import protocols, runner
from harness.trials.conversion import image_to_world
from harness.trials.rehearsal import Rehearsals
from harness.trials.runner import SetSpec
from policies.oracle import OraclePolicy


@pytest.mark.slow
def test_rehearsals_leave_the_real_state_as_it_was():
    specs = assets.load_object_set("known").objects[:3]
    with build_world(specs, "three-finger", rng=np.random.default_rng(4)) as world:
        scene, executor = world.scene, world.executor
        assert executor is not None and world.gripper is not None
        observation, clean_depth = world.camera.observe_with_clean_depth()
        jaws = world.gripper.jaws()
        segmentation = world.camera.segmentation()
        restores: list[int] = []
        restore = scene.restore_state
        scene.restore_state = lambda state: (restores.append(1), restore(state))[1]  # type: ignore[method-assign]
        rehearsals = Rehearsals(executor, lambda c: image_to_world(c, observation, jaws, scene.arena.floor_z),
                                segmentation, require_target=True)
        assert not restores  # a step that rehearses nothing restores nothing
        before, active, steps = scene.save_state(), set(scene.active), scene.physics_steps
        oracle = OraclePolicy()
        from harness.trials.rehearsal import privileged_truth

        truth = privileged_truth(executor, clean_depth, observation, None, segmentation, lambda cs: np.ones(len(cs)),
                                 rehearsals)
        found, order = oracle.candidates(observation, jaws, truth)
        outcomes = [rehearsals(found.grasp(int(i))).outcome for i in order[:40:5]]
        assert rehearsals.count >= 5 and scene.physics_steps > steps  # they ran, in this very MjData
        assert len(restores) == rehearsals.count + 1  # the saved state before the first, and after each
        np.testing.assert_array_equal(scene.save_state(), before)
        assert scene.active == active and outcomes


class _RehearseThenExecute(OraclePolicy):
    """Rehearses one of its convertible candidates and proposes it: drawn at random from far down the
    ranking too, and from worse variants, so that some fail."""

    name = "rehearse-then-execute"

    def __init__(self) -> None:
        super().__init__(along_weight=0.0)  # the ranking this draw of successes and failures was sized on
        self.rehearsals: list = []

    def plan(self, observation, jaws, ground_truth=None):
        found, order = self.candidates(observation, jaws, ground_truth)
        grasps = [found.grasp(int(i)) for i in order[::7][:300]]
        # And worse ones: turned a quarter, or narrower than the object.
        grasps += [replace(g, theta=g.theta + math.pi / 2) for g in grasps[:100]]
        grasps += [replace(g, width_px=0.7 * g.width_px) for g in grasps[:100]]
        executable = [g for g, ok in zip(grasps, ground_truth.screen(grasps), strict=True) if ok]
        if not executable:  # a pile where none of the sampled candidates converts: nothing to compare
            self.rehearsals.append(None)
            return []
        chosen = executable[int(self.rng.integers(len(executable)))]
        # Every other step a whole rehearsal, whose outcome must be the real one's, failures included.
        self.rehearsals.append(ground_truth.rehearse(chosen, stop_early=len(self.rehearsals) % 2 == 0))
        return [chosen]


@pytest.mark.slow
def test_a_rehearsed_grasp_plays_out_as_the_real_attempt(tmp_path, monkeypatch):
    """Over at least 50 attempts in clutter: a rehearsal's success is the real attempt's, and a rehearsal that ran
    to the end (every other one is whole; and every success) has the real attempt's outcome."""
    outcomes: list[str] = []
    real_run_trial = runner.run_trial

    def recorded(*args, **kwargs):
        result = real_run_trial(*args, **kwargs)
        outcomes.append(result.outcome)
        return result

    monkeypatch.setattr(runner, "run_trial", recorded)
    policy = _RehearseThenExecute()
    protocol = protocols.load("clutter5", {"max_attempts": "56", "objects_used": "5"})
    spec = SetSpec(protocol, policy.name, "parallel", "known", 4, run_id="test")
    runner.SetRunner(spec, tmp_path, lambda: policy).run()
    assert 50 <= len(outcomes) == len(policy.rehearsals) <= 56  # the quota can be met before the cap
    pairs = [(r, o) for r, o in zip(policy.rehearsals, outcomes, strict=True) if r is not None]
    assert len(pairs) >= 50
    assert [r.success for r, _ in pairs] == [o == "success" for _, o in pairs]
    assert [r.outcome for r, o in pairs if not r.stopped_early] == [o for r, o in pairs if not r.stopped_early]
    assert sum(not r.stopped_early and o != "success" for r, o in pairs) >= 2  # whole failures compared too
    successes = sum(o == "success" for o in outcomes)
    assert successes >= 5 and len(outcomes) - successes >= 5, "the draw should give successes and failures"


@pytest.mark.parametrize("multiple_counts", [True, False])
def test_a_rehearsal_that_carries_several_objects_counts_only_where_the_protocol_credits_it(multiple_counts):
    from types import SimpleNamespace

    from harness.contract import ImageGrasp, WorldGrasp
    from harness.sim.execution import AttemptRecord, Outcome
    from harness.trials.conversion import Conversion

    outcomes = iter([Outcome.MULTIPLE, Outcome.SUCCESS, Outcome.DROPPED])
    scene = SimpleNamespace(save_state=lambda: "start", restore_state=lambda state: None)
    executor = SimpleNamespace(scene=scene, on_tick=None,
                               attempt=lambda grasp, **_: AttemptRecord(next(outcomes), target="a"))
    grasp = WorldGrasp(np.zeros(3), 0.0, 0.05, 0.01)
    rehearsals = Rehearsals(executor, lambda candidate: Conversion(grasp),  # type: ignore[arg-type]
                            np.zeros((4, 4), np.int32), require_target=True, multiple_counts=multiple_counts)
    several, alone, dropped = (rehearsals(ImageGrasp(1.0, 1.0, 0.0, 10.0)) for _ in range(3))
    assert (several.outcome, several.success, several.counted) == ("multiple", False, multiple_counts)
    assert alone.success and alone.counted and not dropped.counted
