"""A policy's random numbers come from the harness (``Policy.reset``), per set and step, so a
resumed run of a random policy reproduces its rows."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from harness import seeding
from harness.trials import protocols
from harness.trials.runner import TIMING_COLUMNS, SetRunner, SetSpec
from policies.registry import make_policy


class Interrupted(Exception):
    pass


def _rows(path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=list(TIMING_COLUMNS))


def test_the_random_policy_draws_only_from_the_generator_it_is_given():
    from harness.contract import CameraIntrinsics, JawGeometry, Observation

    depth = np.full((48, 64), 0.85, np.float32)
    depth[20:30, 20:40] = 0.80
    pose = np.eye(4)
    pose[:3, :3], pose[2, 3] = np.diag([1.0, -1.0, -1.0]), 0.85  # looking straight down from 0.85 m
    observation = Observation(np.zeros((48, 64, 3), np.uint8), depth, CameraIntrinsics(64, 48, 60, 60, 32, 24), pose,
                              0.0)
    jaws = JawGeometry(0.02, 0.08, 0.02, 0.1, 0.02)
    policy = make_policy("random")
    plans = []
    for _ in range(2):
        policy.reset(seeding.stream(seeding.POLICY, 3, 7))
        plans.append(policy.plan(observation, jaws))
    assert plans[0] == plans[1] and len(plans[0]) == 20
    policy.reset(seeding.stream(seeding.POLICY, 3, 8))
    assert policy.plan(observation, jaws) != plans[0]


@pytest.mark.slow
def test_a_random_policy_run_interrupted_and_resumed_gives_the_rows_of_an_uninterrupted_one(tmp_path):
    spec = SetSpec(protocols.load("smoke", {"max_attempts": "6"}), "random", "three-finger", "known", 4)
    whole = tmp_path / "whole"
    (whole / "sets").mkdir(parents=True)
    SetRunner(spec, whole, lambda: make_policy("random")).run()

    def stop_after_three(row: dict) -> None:
        if int(row["attempt"]) == 3:
            raise Interrupted

    parts = tmp_path / "parts"
    (parts / "sets").mkdir(parents=True)
    with pytest.raises(Interrupted):
        SetRunner(spec, parts, lambda: make_policy("random"), on_row=stop_after_three).run()
    SetRunner(spec, parts, lambda: make_policy("random")).run()
    expected = _rows(whole / "sets" / f"{spec.set_id}.csv")
    assert len(expected) == 6
    pd.testing.assert_frame_equal(_rows(parts / "sets" / f"{spec.set_id}.csv"), expected)
