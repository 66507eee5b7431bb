"""Faults and bad input never cost results: misbehaving policies, physics blow-ups, kills, bad folders."""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.contract import ImageGrasp, Policy
from harness.sim.execution import Executor, Outcome
from harness.trials import protocols
from harness.trials.campaign import run_campaign
from harness.trials.runner import TIMING_COLUMNS, SetSpec
from policies import registry
from policies.oracle import OraclePolicy

REPO = Path(__file__).resolve().parent.parent


class Misbehaves(Policy):
    """Raises, hangs, returns NaN, nothing, a grasp outside the image; then behaves like the oracle."""

    name = "misbehaves"
    needs_ground_truth = True

    def __init__(self) -> None:
        self.calls = 0
        self.oracle = OraclePolicy()

    def plan(self, observation, jaws, ground_truth=None):
        self.calls += 1
        if self.calls == 1:
            raise ValueError("the network fell over")
        if self.calls == 2:
            time.sleep(30)
        if self.calls == 3:
            return [ImageGrasp(math.nan, 100.0, 0.0, 40.0, confidence=0.9)]
        if self.calls == 4:
            return []
        if self.calls == 5:
            return [ImageGrasp(5000.0, -20.0, 0.0, 40.0, confidence=0.9)]
        return self.oracle.plan(observation, jaws, ground_truth)


def _specs(policy: str, overrides=None, grippers=("three-finger",)) -> list[SetSpec]:
    loaded = protocols.load("smoke", overrides or {})
    return [SetSpec(loaded, policy, g, loaded.groups[0], 0, run_id="faults") for g in grippers]


def _rows(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=list(TIMING_COLUMNS))


@pytest.mark.slow
def test_a_misbehaving_policy_is_recorded_with_the_reason_and_the_run_goes_on(tmp_path, monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, Misbehaves.name, Misbehaves)
    started = time.time()
    result = run_campaign(_specs("misbehaves", {"policy_timeout_s": "0.5"}), tmp_path / "run", show_progress=False)
    assert time.time() - started < 25, "the hanging policy was not stopped"
    rows = result.trials
    assert rows["outcome"].tolist()[:5] == ["policy_error", "policy_error", "no_grasp", "no_grasp", "no_grasp"]
    details = rows["detail"].tolist()
    assert "ValueError: the network fell over" in details[0]
    assert "PolicyTimeout" in details[1] and "policy_timeout_s" in details[1]
    assert "not a number" in details[2]
    assert "proposed nothing" in details[3]
    assert "outside the 640x480 image" in details[4]
    # ... and the set still reaches its quota once the policy behaves.
    assert sorted(rows.loc[rows["credited"] != "", "credited"].value_counts().tolist()) == [2, 2]


@pytest.mark.slow
def test_physics_divergence_mid_run_is_invalid_not_counted_and_the_scene_is_rebuilt(tmp_path, monkeypatch):
    original = Executor._run
    state = {"runs": 0}

    def diverge_once(self, phase, seconds, until=None):
        state["runs"] += 1
        if phase == "close" and state.get("done") is None:
            state["done"] = True
            self.scene.data.qvel[self.scene.dof_adr[min(self.scene.active)]] = np.nan
        return original(self, phase, seconds, until)

    monkeypatch.setattr(Executor, "_run", diverge_once)
    result = run_campaign(_specs("oracle"), tmp_path / "run", show_progress=False)
    rows = result.trials
    first = rows.iloc[0]
    assert first["outcome"] == "invalid" and str(first["counted"]) == "False"
    assert "non-finite" in first["detail"] or "mjWARN_BAD" in first["detail"]
    assert first["replaced"] != ""  # everything was placed again
    assert sorted(rows.loc[rows["credited"] != "", "credited"].value_counts().tolist()) == [2, 2]
    executed = (rows["counted"].astype(str) == "True") & ~rows["outcome"].isin(["no_grasp", "policy_error"])
    assert result.summary.loc[0, "executed"] == int(executed.sum())
    assert result.summary.loc[0, "steps"] == int((rows["counted"].astype(str) == "True").sum())


@pytest.mark.slow
def test_an_object_that_falls_through_the_bin_makes_the_attempt_invalid():
    from test_execution import _placed, _top

    from harness.contract import WorldGrasp

    scene = _placed([("056_tennis_ball", 0.0, 0.0)])
    adr = scene.qpos_adr[0]

    def sink(phase: str) -> None:
        if phase == "release":
            scene.data.qpos[adr + 2] = -0.3

    top = _top(scene, 0)
    record = Executor(scene, on_tick=sink).attempt(WorldGrasp(np.array([0.0, 0.0, top]), 0.0, 0.09, top - 0.03))
    assert record.outcome is Outcome.INVALID
    assert "fell through the bin floor" in record.detail


def _rows_written(out: Path) -> int:
    return sum(max(0, len(path.read_text().splitlines()) - 1) for path in (out / "sets").glob("*.csv"))


@pytest.mark.slow
def test_ten_random_kills_and_resumes_end_with_the_rows_of_an_uninterrupted_run(tmp_path):
    command = [sys.executable, "-m", "harness", "run", "--protocol", "smoke", "--policy", "oracle", "--gripper", "all",
               "--override", "successes_per_object=4"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    subprocess.run([*command, "--out", str(tmp_path / "whole")], check=True, capture_output=True, cwd=REPO, env=env)
    out = tmp_path / "killed"
    chance = random.Random(7)
    kills = 0
    for _ in range(10):
        resume = ["--resume"] if out.exists() else []
        before = _rows_written(out) if out.exists() else 0
        process = subprocess.Popen([*command, "--out", str(out), *resume], cwd=REPO, env=env,
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # Kill once this round has written a row, at a random moment after it (mid-attempt or mid-write).
        deadline = time.time() + 120
        while process.poll() is None and time.time() < deadline and (not out.exists() or _rows_written(out) <= before):
            time.sleep(0.01)
        time.sleep(chance.uniform(0.0, 0.3))
        if process.poll() is None:
            process.send_signal(signal.SIGKILL)
            kills += 1
        process.wait()
    done = subprocess.run([*command, "--out", str(out), "--resume"], capture_output=True, cwd=REPO, env=env, text=True)
    assert done.returncode == 0, done.stderr
    assert kills >= 8, f"only {kills} of 10 runs were killed before they finished"
    pd.testing.assert_frame_equal(_rows(tmp_path / "whole" / "trials.csv"), _rows(out / "trials.csv"))


@pytest.mark.slow
def test_a_disk_that_fills_mid_run_keeps_every_row_written_and_the_resume_ends_as_an_uninterrupted_run(
        tmp_path, monkeypatch):
    """Checkpoints and rows are written on a thread of their own: a failed checkpoint still stops the
    run with the disk's error, and no row lands after it."""
    from harness.trials import runner

    specs = _specs("oracle", {"successes_per_object": "2"})
    run_campaign(specs, tmp_path / "whole", show_progress=False)
    real, calls = runner._atomic_write, []

    def fills(path, data):
        calls.append(path)
        if len(calls) == 4:  # the checkpoint after the third step
            raise OSError(28, "No space left on device")
        real(path, data)

    monkeypatch.setattr(runner, "_atomic_write", fills)
    with pytest.raises(OSError, match="No space left on device"):
        run_campaign(specs, tmp_path / "full", show_progress=False)
    assert _rows_written(tmp_path / "full") == 2
    monkeypatch.setattr(runner, "_atomic_write", real)
    run_campaign(specs, tmp_path / "full", resume=True, show_progress=False)
    pd.testing.assert_frame_equal(_rows(tmp_path / "whole" / "trials.csv"), _rows(tmp_path / "full" / "trials.csv"))


def test_a_full_disk_is_refused_at_start(tmp_path, monkeypatch):
    from harness.contract import HarnessError

    real_write = Path.write_bytes

    def full(self, data):
        if self.name == ".write-test":
            raise OSError(28, "No space left on device")
        return real_write(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(HarnessError, match=r"cannot write results to .*No space left on device"):
        run_campaign(_specs("oracle"), tmp_path / "run", show_progress=False)


def test_an_output_folder_that_cannot_be_made_is_refused_at_start(tmp_path):
    from harness.contract import HarnessError

    blocker = tmp_path / "results"
    blocker.write_text("a file where the run folder should go")
    with pytest.raises(HarnessError, match=r"cannot write results to .*run"):
        run_campaign(_specs("oracle"), blocker / "run", show_progress=False)
    assert blocker.read_text() == "a file where the run folder should go"


@pytest.mark.parametrize("argv, message", [
    (["run", "--protocol", "smoke", "--policy", "oracle", "--gripper", "claw"], "unknown gripper 'claw'"),
    (["run", "--protocol", "smoke", "--policy", "oracle", "--objects", "nope"], "unknown object set 'nope'"),
    (["run", "--protocol", "nope", "--policy", "oracle"], "nope"),
    (["run", "--protocol", "smoke", "--policy", "affga", "--weights", "/nowhere.pt"], "no weights at /nowhere.pt"),
    (["run", "--protocol", "smoke", "--policy", "affga", "--policy-option", "candidates=best"],
     "candidates must be all, peaks or max"),
    (["run", "--protocol", "smoke", "--policy", "affga", "--policy-option", "blur=wide"],
     "affga: blur must be zero or more pixels, got 'wide'"),
    (["run", "--protocol", "smoke", "--policy", "oracle", "--policy-option", "candidates"], "expected KEY=VALUE"),
    (["run", "--protocol", "smoke", "--policy", "oracle", "--policy-option", "speed=3"], "does not take ['speed']"),
    (["run", "--protocol", "smoke", "--policy", "oracle", "--policy-option", "along_weight=heavy"],
     "policy 'oracle' cannot take the options {'along_weight': 'heavy'}"),
    (["run", "--protocol", "smoke", "--policy", "ceiling", "--policy-option", "along_weight=nan"],
     "along_weight must be a finite number, got nan"),
    (["run", "--protocol", "smoke", "--policy", "oracle", "--policy-option", "angle_step_deg=0"],
     "angle_step_deg must be more than 0 and at most 180 degrees, got 0"),
    (["dataset", "show", "/nowhere"], "not a dataset folder"),
    (["train", "--policy", "affga", "--data", "/nowhere"], "not a dataset folder"),
    (["calibrate", "--policy", "rectangle", "--gripper", "claw"], "unknown gripper 'claw'"),
    (["calibrate", "--policy", "rectangle", "--factors", "1", "0"], "widen must be a positive factor"),
    (["calibrate", "--policy", "rectangle", "--option", "blur", "--values", "2", "-1"],
     "calibration values: blur must be zero or more pixels"),
    (["calibrate", "--policy", "rectangle", "--weights", "/nowhere.pt"], "no weights at /nowhere.pt"),
])
def test_bad_command_lines_exit_with_a_message_and_write_nothing(argv, message, capsys, tmp_path, monkeypatch):
    from harness.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "results").exists()
