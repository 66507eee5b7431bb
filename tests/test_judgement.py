"""What a success means (paper A: the grasp transports the target object to the receptacle) and how
the headline rate counts: every step the robot was asked to grasp."""

from __future__ import annotations

import json
from dataclasses import replace
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest

from harness.contract import Policy
from harness.sim.camera import DepthNoise, OverheadCamera
from harness.sim.execution import Executor, Outcome, held_between_jaws
from harness.trials import protocols
from harness.trials.campaign import run_campaign
from harness.trials.protocol import Protocol
from harness.trials.rehearsal import planned_target
from harness.trials.results import summarize
from harness.trials.rules import QuotaRules
from harness.trials.runner import SetSpec
from harness.trials.trial import run_trial
from policies import registry
from policies.oracle import OraclePolicy
from tests.test_execution import _placed

# ------------------------------------------------------------ held between opposing jaws

def _contacts(*pairs: tuple[int, int]) -> np.ndarray:
    return np.array(pairs, dtype=int).reshape(-1, 2)


# geoms 0-2: pads of fingers 1, 2, 3; geom 3: finger 1's knuckle; geom 4: finger 2's knuckle;
# geom 5: the palm; geoms 6, 7: objects 0 and 1
GEOM_OBJECT = np.array([-1, -1, -1, -1, -1, -1, 0, 1])
GEOM_FINGER = np.array([1, 2, 3, 1, 2, 0, 0, 0])


def test_held_needs_finger_1_against_finger_2_or_3():
    assert held_between_jaws(_contacts((0, 6), (6, 1)), GEOM_OBJECT, GEOM_FINGER) == {0: {1, 2}}
    assert held_between_jaws(_contacts((6, 0), (2, 6)), GEOM_OBJECT, GEOM_FINGER) == {0: {1, 3}}
    # an enveloping grasp: the proximal links of opposing fingers
    assert held_between_jaws(_contacts((3, 6), (4, 6)), GEOM_OBJECT, GEOM_FINGER) == {0: {1, 2}}


def test_fingers_2_and_3_alone_are_one_jaw_not_a_grasp():
    assert held_between_jaws(_contacts((1, 6), (2, 6), (4, 6)), GEOM_OBJECT, GEOM_FINGER) == {}


def test_a_single_finger_or_the_palm_does_not_hold():
    assert held_between_jaws(_contacts((3, 6), (0, 6), (5, 6)), GEOM_OBJECT, GEOM_FINGER) == {}
    assert held_between_jaws(_contacts((0, 6), (1, 7)), GEOM_OBJECT, GEOM_FINGER) == {}
    assert held_between_jaws(_contacts(), GEOM_OBJECT, GEOM_FINGER) == {}


# ------------------------------------------------------------ the judgement in physics

def _brick_and_ball():
    return _placed([("061_foam_brick", -0.05, 0.0), ("056_tennis_ball", 0.07, 0.0)])


@pytest.fixture(scope="module")
def brick_grasp():
    """The oracle's grasp on the brick beside a ball, and the record of executing it."""
    scene = _brick_and_ball()
    camera = OverheadCamera(scene)
    result = run_trial(Executor(scene), camera, OraclePolicy(), target=0)
    camera.close()
    return result


@pytest.mark.slow
def test_the_target_is_the_object_under_the_grasp_pixel_and_success_records_the_hold(brick_grasp):
    assert brick_grasp.outcome == "success", brick_grasp.detail
    record = brick_grasp.attempt
    assert brick_grasp.target == record.target == record.judged == "061_foam_brick"
    touching = record.held_after_lift["061_foam_brick"]
    assert "pad 1" in touching and {"pad 2", "pad 3"} & set(touching)
    assert record.held_at_receptacle == ["061_foam_brick"]


@pytest.mark.slow
def test_transporting_another_object_than_the_target_is_a_wrong_object_failure(brick_grasp):
    grasp = brick_grasp.conversion.grasp
    record = Executor(_brick_and_ball()).attempt(grasp, target=1)
    assert record.outcome is Outcome.WRONG_OBJECT
    assert record.target == "056_tennis_ball" and record.judged == "061_foam_brick"
    assert record.transported == ["061_foam_brick"]
    relaxed = Executor(_brick_and_ball()).attempt(grasp, target=1, require_target=False)
    assert relaxed.outcome is Outcome.SUCCESS


@pytest.mark.slow
def test_an_object_in_the_receptacle_that_was_not_held_is_not_a_success(brick_grasp, monkeypatch):
    monkeypatch.setattr(Executor, "_held", lambda self: {})
    record = Executor(_brick_and_ball()).attempt(brick_grasp.conversion.grasp, target=0)
    assert record.transported == ["061_foam_brick"]
    assert record.outcome is Outcome.UNHELD and "not held" in record.detail


@pytest.mark.slow
def test_an_object_still_moving_in_the_receptacle_is_not_judged_there(brick_grasp):
    scene = _brick_and_ball()
    scene.rest_speed = 0.0  # nothing counts as at rest
    record = Executor(scene).attempt(brick_grasp.conversion.grasp, target=0)
    assert record.outcome is not Outcome.SUCCESS and record.transported == []
    assert "still moving" in record.detail


def test_the_planned_target_reads_the_segmentation_at_the_grasp_pixel():
    segmentation = np.full((20, 30), -1)
    segmentation[5:10, 5:10] = 2
    assert planned_target(segmentation, 7.2, 6.8) == 2
    assert planned_target(segmentation, 11.0, 7.0) == 2  # an edge pixel: the object within 2 px
    assert planned_target(segmentation, 20.0, 15.0) is None
    assert planned_target(segmentation, -5.0, 3.0) is None


def test_several_objects_credit_only_what_reached_the_receptacle():
    rules = QuotaRules(Protocol(name="p"), ["a", "b", "c"], np.random.default_rng(0))
    in_hand_only = SimpleNamespace(outcome="multiple", attempt=SimpleNamespace(transported=[], held_after_close=["a"]))
    assert rules.credit(in_hand_only) is None
    both = SimpleNamespace(outcome="multiple", attempt=SimpleNamespace(transported=["a", "b"], held_after_close=["c"]))
    assert rules.credit(both) in {"a", "b"}


# ------------------------------------------------------------ accounting

def _rows(outcomes: list[str]) -> pd.DataFrame:
    return pd.DataFrame([{"protocol": "p", "policy": "x", "gripper": "g", "objects_per_scene": "1", "group": "known",
                          "set_id": "s", "object": "a", "round": "0", "outcome": outcome,
                          "failure_type": "" if outcome == "success" else outcome,
                          "counted": str(outcome != "invalid"), "credited": "a" if outcome == "success" else "",
                          "privileged": "False"} for outcome in outcomes])


def test_the_headline_counts_every_step_and_the_executed_rate_is_apart():
    summary = summarize(_rows(["success", "success", "no_grasp", "policy_error", "blocked", "invalid"]),
                        {"p": Protocol(name="p", kind="attempts")})
    row = summary.iloc[0]
    assert row.steps == 5 and row.executed == 3 and row.successes == 2 and row.invalid == 1
    assert row.success_rate == pytest.approx(2 / 5)
    assert row.executed_success_rate == pytest.approx(2 / 3)
    assert row.ci95_low < 0.4 < row.ci95_high


class NeverProposes(Policy):
    name = "never-proposes"
    inputs = "depth"

    def plan(self, observation, jaws, ground_truth=None):
        return []


@pytest.mark.slow
def test_in_household150_a_no_grasp_step_uses_one_of_the_objects_trials(tmp_path, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, NeverProposes.name, NeverProposes)
    protocol = protocols.load("household150", {"objects_used": "2", "attempts_per_object": "3"})
    result = run_campaign([SetSpec(protocol, NeverProposes.name, "three-finger", "common", 0)], tmp_path / "run",
                          show_progress=False)
    assert len(result.trials) == 6 and set(result.trials["outcome"]) == {"no_grasp"}
    row = result.summary.iloc[0]
    assert row.steps == 6 and row.success_rate == 0.0 and row.executed == 0


class AsksTwice(Policy):
    """Plans ``first``; asked again, ``again`` (an exception is raised)."""

    name = "asks-twice"
    inputs = "depth"

    def __init__(self, first, again):
        self.first, self.again, self.asked = first, again, 0

    def plan(self, observation, jaws, ground_truth=None):
        return self.first

    def plan_again(self, observation, jaws):
        self.asked += 1
        if isinstance(self.again, Exception):
            raise self.again
        return self.again


@pytest.mark.slow
def test_a_policy_is_asked_again_only_when_nothing_it_planned_can_be_executed(brick_grasp):
    usable = brick_grasp.candidate
    too_wide = replace(usable, width_px=usable.width_px * 20)

    def trial(policy):
        scene = _brick_and_ball()  # as the oracle saw it
        camera = OverheadCamera(scene)
        try:
            return run_trial(Executor(scene), camera, policy, target=0)
        finally:
            camera.close()

    twice = AsksTwice([too_wide], [usable])
    result = trial(twice)
    assert twice.asked == 1 and result.outcome == "success" and result.candidate == usable
    assert result.candidates == 2 and "more than the gripper opens" in result.rejections[0]
    once = AsksTwice([usable], [too_wide])
    assert trial(once).candidate == usable and once.asked == 0
    assert trial(AsksTwice([too_wide], [too_wide])).outcome == "no_grasp"
    failing = trial(AsksTwice([too_wide], ValueError("no maps")))
    assert failing.outcome == "policy_error" and "ValueError: no maps" in failing.detail


# ------------------------------------------------------------ privileged policies and depth

class Spy(Policy):
    name = "spy"
    inputs = "depth"
    seen: ClassVar[list] = []

    def plan(self, observation, jaws, ground_truth=None):
        Spy.seen.append(ground_truth)
        return []


class DeepSpy(Spy):
    def defers_shallow_grasps(self, jaws):
        return True


@pytest.mark.slow
def test_a_policy_that_does_not_declare_ground_truth_receives_none():
    scene = _placed([("013_apple", 0.0, 0.0)])
    camera = OverheadCamera(scene)
    Spy.seen = []
    run_trial(Executor(scene), camera, Spy(), target=0)
    assert Spy.seen == [None]
    assert run_trial(Executor(scene), camera, OraclePolicy(), target=0).candidate is not None
    camera.close()


@pytest.mark.slow
def test_shallow_grasps_go_last_for_unprivileged_policies_only_where_the_protocol_asks(monkeypatch):
    from harness.trials import trial

    scene = _placed([("013_apple", 0.0, 0.0)])
    camera = OverheadCamera(scene)
    asked = []
    select = trial.select_grasp
    monkeypatch.setattr(trial, "select_grasp", lambda *args, **kwargs: asked.append(kwargs["shallow_m"]) or select(
        *args, **kwargs))
    try:
        for policy, shallow_last in ((Spy(), True), (Spy(), False), (OraclePolicy(), True), (DeepSpy(), False)):
            run_trial(Executor(scene), camera, policy, target=0, shallow_last=shallow_last)
    finally:
        camera.close()
    # One 3 mm step, give or take; the oracle orders its own; a policy may ask for it itself.
    assert asked == [pytest.approx(0.0035), None, None, pytest.approx(0.0035)]
    assert not protocols.load("clutter10").shallow_grasps_last  # paper A's rule by default
    assert protocols.load("clutter10", {"shallow_grasps_last": "true"}).shallow_grasps_last


@pytest.mark.slow
def test_privileged_policies_are_marked_in_the_manifest_and_the_summary(tmp_path):
    protocol = protocols.load("smoke", {"successes_per_object": "1"})
    result = run_campaign([SetSpec(protocol, "oracle", "three-finger", "known", 0)], tmp_path / "run",
                          show_progress=False)
    assert json.loads((tmp_path / "run" / "manifest.json").read_text())["privileged"] is True
    assert bool(result.summary.iloc[0].privileged) is True


def test_depth_noise_is_on_in_every_protocol_and_has_the_d435i_error_at_the_camera_height():
    for name in ("single", "clutter10", "household150", "pile5"):
        assert protocols.load(name).depth_noise
    depth = np.full((200, 200), 0.85, np.float32)
    error = DepthNoise().apply(depth, np.random.default_rng(0)) - depth
    assert 0.0030 < error.std() < 0.0038  # 3.4 mm RMS at 0.85 m
    assert not protocols.load("single", {"depth_noise": "false"}).depth_noise


@pytest.mark.slow
def test_rows_record_the_target_the_hold_and_the_judged_object(tmp_path):
    protocol = protocols.load("smoke", {"successes_per_object": "1"})
    result = run_campaign([SetSpec(protocol, "oracle", "three-finger", "known", 0)], tmp_path / "run",
                          show_progress=False)
    trials = pd.read_csv(tmp_path / "run" / "trials.csv", keep_default_na=False, dtype=str)
    assert {"target", "held_after_lift", "judged", "privileged"} <= set(trials.columns)
    successes = trials[trials["outcome"] == "success"]
    assert len(successes) == len(result.trials[result.trials["outcome"] == "success"]) >= 1
    for row in successes.itertuples():
        assert row.target == row.judged == row.credited == row.object
        name, parts = row.held_after_lift.split(":")
        assert name == row.object and {"pad 1", "link 1"} & set(parts.split("+"))
        assert float(row.world_z) >= float(row.depth_m)  # the grasp point's surface, the TCP's depth
    assert (successes["world_z"].astype(float) > successes["depth_m"].astype(float)).any()


def test_the_paper_layout_names_the_objects_short_of_quota_beside_both_rates():
    from harness.trials.reproduce import paper_layout

    summary = pd.DataFrame([{"protocol": "single", "policy": "affga", "gripper": "parallel", "group": "known",
                             "steps": 50,
                             "success_rate": 0.4, "ci95_low": 0.3, "ci95_high": 0.5, "executed": 25,
                             "executed_success_rate": 0.8, "objects_short_of_quota": 1,
                             "short_of_quota": "051_large_clamp 7/10"}])
    layout = paper_layout("table5", summary)
    cell = layout.iloc[0]["M=1"]
    assert cell.startswith("40.00 [30.0-50.0] n=50; executed 80.00 n=25; short of quota: 051_large_clamp 7/10")
    assert layout.iloc[0]["policy"] == "affga" and layout.iloc[0]["M=5"] == "not run"
    assert layout.iloc[1]["policy"] == "paper (real robot)" and layout.iloc[1]["M=1"] == "99.50"
    assert set(layout["gripper"]) == {"parallel"}  # a gripper that was not run has no rows


def test_a_table_can_be_run_for_some_of_its_grippers():
    from harness.contract import HarnessError
    from harness.trials.reproduce import table_specs

    specs = table_specs("table5", ["triangle", "affga"], 0, {}, ["three-finger"])
    assert {s.gripper for s in specs} == {"three-finger"} and len(specs) == 2 * 3 * 2
    assert len(table_specs("table5", ["affga"], 0, {})) == 3 * 2 * 2
    with pytest.raises(HarnessError, match="grippers"):
        table_specs("table4b", ["triangle"], 0, {}, ["parallel"])


def test_the_depth_filter_is_a_separable_5_pixel_median_that_keeps_edges():
    from scipy.ndimage import median_filter

    from harness.sim.camera import denoise_depth

    depth = np.random.default_rng(3).normal(0.85, 0.003, (60, 80)).astype(np.float32)
    expected = median_filter(median_filter(depth, (1, 5), mode="nearest"), (5, 1), mode="nearest")
    np.testing.assert_array_equal(denoise_depth(depth), expected)
    step = np.full((40, 40), 0.85, np.float32)
    step[:, 20:] = 0.80  # an object's edge: a median keeps it where a mean would smear it
    np.testing.assert_array_equal(denoise_depth(step), step)
    assert denoise_depth(depth).std() < depth.std() / 2
