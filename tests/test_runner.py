"""The protocol runner's rules, its tables, worker-count independence and crash safety."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.contract import HarnessError, Policy
from harness.sim.execution import AttemptRecord, Outcome
from harness.trials import protocols, runner
from harness.trials.campaign import rebuild, run_campaign
from harness.trials.results import wilson_interval
from harness.trials.runner import TIMING_COLUMNS, SetSpec
from harness.trials.trial import TrialResult
from policies import registry

REPO = Path(__file__).resolve().parent.parent


class ProposesNothing(Policy):
    name = "nothing"

    def plan(self, observation, jaws, ground_truth=None):
        return []


@pytest.fixture
def scripted(monkeypatch):
    monkeypatch.setitem(registry.BUILTIN, ProposesNothing.name, ProposesNothing)


def _specs(protocol: str, policy: str = "oracle", grippers=("three-finger",), overrides=None) -> list[SetSpec]:
    loaded = protocols.load(protocol, overrides or {})
    return [SetSpec(loaded, policy, g, loaded.groups[0], 0, run_id="test") for g in grippers]


def _without_timing(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False).drop(columns=list(TIMING_COLUMNS))


@pytest.mark.slow
def test_smoke_with_the_oracle_and_a_summary_consistent_with_the_rows(tmp_path):
    result = run_campaign(_specs("smoke"), tmp_path / "run", show_progress=False, snapshots="all")
    trials = pd.read_csv(tmp_path / "run" / "trials.csv", keep_default_na=False)
    assert len(list((tmp_path / "run" / "snapshots").rglob("*.png"))) == len(trials)
    summary = pd.read_csv(tmp_path / "run" / "summary.csv")
    steps = trials[trials["counted"]]
    executed = steps[~steps["outcome"].isin(["no_grasp", "policy_error"])]
    successes = int((steps["outcome"] == "success").sum())
    assert summary.loc[0, "steps"] == len(steps) and summary.loc[0, "successes"] == successes
    assert summary.loc[0, "executed"] == len(executed)
    assert summary.loc[0, "executed_success_rate"] == pytest.approx(successes / len(executed))
    # The headline counts every step the robot was asked to grasp, abstentions included.
    assert summary.loc[0, "success_rate"] == pytest.approx(successes / len(steps))
    low, high = wilson_interval(successes, len(steps))
    assert summary.loc[0, "ci95_low"] == pytest.approx(low) and summary.loc[0, "ci95_high"] == pytest.approx(high)
    # Quotas retire objects: each of the two objects is credited exactly twice, and then the set ends.
    assert sorted(trials.loc[trials["credited"] != "", "credited"].value_counts().to_list()) == [2, 2]
    assert summary.loc[0, "objects_short_of_quota"] == 0
    assert (tmp_path / "run" / "manifest.json").exists()
    rebuilt = rebuild(tmp_path / "run")
    pd.testing.assert_frame_equal(rebuilt.summary.reset_index(drop=True), result.summary.reset_index(drop=True),
                                  check_dtype=False)
    assert (tmp_path / "run" / "summary.png").exists()


@pytest.mark.slow
def test_five_failures_trigger_a_re_place_and_the_cap_ends_a_hopeless_set(tmp_path, scripted):
    specs = _specs("smoke", policy="nothing", overrides={"max_attempts": "11"})
    result = run_campaign(specs, tmp_path / "run", show_progress=False)
    rows = result.trials
    assert len(rows) == 11 and (rows["outcome"] == "no_grasp").all()
    replaced = rows[rows["replaced"] != ""]["attempt"].astype(int).tolist()
    assert replaced == [5, 10]
    assert rows["consecutive_failures"].astype(int).tolist() == [0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0]
    assert result.summary.loc[0, "objects_short_of_quota"] == 2  # reported, not dropped silently


@pytest.mark.slow
def test_a_double_grasp_sends_exactly_one_object_to_the_receptacle(tmp_path, monkeypatch):
    real = runner.run_trial
    calls = []

    def double_grasp(executor, camera, policy, **kwargs):
        scene = executor.scene
        if calls:
            return real(executor, camera, policy, **kwargs)
        calls.append(1)
        taken = sorted(scene.active)[:2]
        for k, index in enumerate(taken):
            x, y = scene.arena.receptacle_centre
            scene.set_object_pose(index, [x - 0.05 + 0.1 * k, y, 0.06], [1, 0, 0, 0])
        scene.settle()
        names = [scene.objects[i].name for i in taken]
        record = AttemptRecord(Outcome.MULTIPLE, target=names[0], transported=names)
        return TrialResult(Outcome.MULTIPLE.value, attempt=record)

    monkeypatch.setattr(runner, "run_trial", double_grasp)
    specs = _specs("clutter5", overrides={"successes_per_object": "1", "objects_used": "5", "max_attempts": "1"})
    spec = specs[0]
    set_runner = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    set_runner.run()
    row = pd.read_csv(set_runner.rows_path, keep_default_na=False).iloc[0]
    taken = row["transported"].split(";")
    assert row["outcome"] == "success" and row["credited"] in taken
    other = next(name for name in taken if name != row["credited"])
    assert row["replaced"] == other
    scene = set_runner.scene
    assert set_runner.counters.successes[row["credited"]] == 1 and set_runner.counters.successes[other] == 0
    assert scene.in_bin(set_runner.names.index(other))
    assert set_runner.names.index(row["credited"]) not in scene.active


@pytest.mark.slow
def test_the_grasps_blocked_since_anything_moved_reach_the_next_step_and_survive_a_resume(tmp_path, monkeypatch):
    from harness.contract import ImageGrasp

    seen: list[tuple] = []
    outcomes = iter(["blocked", "blocked", "pushed", "blocked", "blocked", "blocked"])

    def scripted(executor, camera, policy, **kwargs):
        seen.append(tuple(grasp.u for grasp in kwargs["blocked"]))
        step = len(seen)
        return TrialResult(next(outcomes), candidate=ImageGrasp(float(step), 2.0, 0.5, 30.0, confidence=0.9))

    monkeypatch.setattr(runner, "run_trial", scripted)
    spec = _specs("single", overrides={"successes_per_object": "1", "objects_used": "1", "max_attempts": "4"})[0]
    first = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    first.run()
    # A push moves things: the list starts again after it.
    assert seen == [(), (1.0,), (1.0, 2.0), ()]
    assert [(g.u, g.confidence) for g in first.blocked] == [(4.0, 1.0)]
    resumed = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    assert resumed._load() and resumed.blocked == first.blocked


@pytest.mark.slow
def test_the_sets_failures_reach_the_next_steps_until_their_objects_are_placed_again(tmp_path, monkeypatch):
    from harness.contract import ImageGrasp, WorldGrasp
    from harness.trials.conversion import Conversion

    seen: list[tuple] = []
    on = [0, 1, 0, 2, 3, 4]  # five failures in a row, and the objects are placed again

    def scripted(executor, camera, policy, **kwargs):
        seen.append(tuple((failure.object, failure.outcome) for failure in kwargs["failed"]))
        name = executor.scene.objects[on[len(seen) - 1]].name
        centre = executor.scene.centre_of_mass(on[len(seen) - 1])
        tried = WorldGrasp(centre + np.array([0.01, 0.0, 0.02]), math.pi / 2, 0.06, centre[2])
        return TrialResult("dropped", candidate=ImageGrasp(float(len(seen)), 2.0, 0.5, 30.0, confidence=0.9),
                           conversion=Conversion(tried), attempt=AttemptRecord(Outcome.DROPPED, target=name),
                           target=name)

    monkeypatch.setattr(runner, "run_trial", scripted)
    spec = _specs("clutter5", overrides={"objects_used": "5", "max_attempts": "6"})[0]
    first = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    first.run()
    names = first.names
    assert seen == [(), *[tuple((names[i], "dropped") for i in on[:k]) for k in range(1, 5)], ()]
    (kept,) = first.failed
    assert kept.object == names[4] and kept.grasp == ImageGrasp(6.0, 2.0, 0.5, 30.0)
    assert np.allclose(kept.centre_of_mass, first.scene.centre_of_mass(4))  # nothing moved it since
    # The grasp in the object's frame: 1 cm along world x and 2 cm up from its centre, arrow along world y.
    rotation = first.scene.object_rotation(4)
    assert np.allclose(kept.in_object, [*rotation.T @ [0.01, 0.0, 0.02], *rotation.T @ [0.0, 1.0, 0.0]])
    resumed = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    assert resumed._load() and resumed.failed == first.failed
    # A checkpoint written before the grasps were kept in their objects' frames still resumes, without them.
    with np.load(first.state_path) as data:
        physics, meta = data["physics"], json.loads(str(data["meta"]))
    meta["failed"] = [entry[:4] for entry in meta["failed"]]
    np.savez(first.state_path, physics=physics, meta=np.array(json.dumps(meta)))
    older = runner.SetRunner(spec, tmp_path, lambda: registry.make_policy("oracle"))
    assert older._load() and older.failed == [replace(kept, in_object=()) for kept in first.failed]


@pytest.mark.slow
def test_results_do_not_depend_on_the_number_of_workers(tmp_path):
    specs = _specs("smoke", grippers=("three-finger", "parallel"))
    run_campaign(specs, tmp_path / "one", workers=1, show_progress=False)
    run_campaign(specs, tmp_path / "two", workers=2, show_progress=False)
    pd.testing.assert_frame_equal(_without_timing(tmp_path / "one" / "trials.csv"),
                                  _without_timing(tmp_path / "two" / "trials.csv"))


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["oracle", "ceiling"])
def test_a_run_killed_mid_set_and_resumed_equals_an_uninterrupted_run(tmp_path, policy):
    command = [sys.executable, "-m", "harness", "run", "--protocol", "smoke", "--policy", policy]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    subprocess.run([*command, "--out", str(tmp_path / "whole")], check=True, capture_output=True, cwd=REPO, env=env)
    interrupted = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(interrupted)], cwd=REPO, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rows = interrupted / "sets" / f"smoke-{policy}-three-finger-known-m1-s0.csv"
    deadline = time.time() + 120
    while time.time() < deadline and (not rows.exists() or len(rows.read_text().splitlines()) < 3):
        time.sleep(0.05)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(rows.read_text().splitlines()) < 5, "the run finished before it could be killed"
    done = subprocess.run([*command, "--out", str(interrupted), "--resume"], capture_output=True, cwd=REPO, env=env,
                          text=True)
    assert done.returncode == 0, done.stderr
    pd.testing.assert_frame_equal(_without_timing(tmp_path / "whole" / "trials.csv"),
                                  _without_timing(interrupted / "trials.csv"))


def test_an_existing_run_is_never_overwritten_and_a_bad_folder_is_refused_at_start(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "trials.csv").write_text("precious\n")
    with pytest.raises(HarnessError, match="already holds results; pass --resume"):
        run_campaign(_specs("smoke"), out, show_progress=False)
    assert (out / "trials.csv").read_text() == "precious\n"
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(HarnessError, match="cannot write results"):
        run_campaign(_specs("smoke"), blocker / "run", show_progress=False)


def test_unknown_policy_lists_the_available_ones(capsys):
    from harness.cli import main

    assert main(["run", "--protocol", "smoke", "--policy", "nope"]) == 2
    expected = ("unknown policy 'nope'; available: affga, ceiling, heuristic, oracle, random, rectangle, remote, "
                "triangle")
    assert expected in capsys.readouterr().err


@pytest.mark.slow
def test_a_local_ray_cluster_gives_the_same_rows_as_local_workers(tmp_path):
    pytest.importorskip("ray")
    specs = _specs("smoke", grippers=("three-finger", "parallel"))
    run_campaign(specs, tmp_path / "local", workers=2, show_progress=False)
    run_campaign(specs, tmp_path / "ray", workers=2, backend="ray", show_progress=False)
    pd.testing.assert_frame_equal(_without_timing(tmp_path / "local" / "trials.csv"),
                                  _without_timing(tmp_path / "ray" / "trials.csv"))


def test_a_worker_count_below_one_is_refused(capsys):
    from harness.cli import main

    with pytest.raises(SystemExit):
        main(["run", "--protocol", "smoke", "--policy", "random", "--workers", "0"])
    assert "must be at least 1" in capsys.readouterr().err


def test_a_bad_override_blames_the_command_line_not_the_file():
    from harness.contract.errors import HarnessError
    from harness.trials import protocols

    with pytest.raises(HarnessError, match=r"^--override successes_per_object=0"):
        protocols.load("smoke", {"successes_per_object": "0"})


def test_the_manifest_records_the_command_as_typed():
    from harness.trials.campaign import typed_command

    assert typed_command(["/x/harness/__main__.py", "run", "--protocol", "smoke"]) == [
        "python", "-m", "harness", "run", "--protocol", "smoke"]


def test_the_manifest_records_the_cpu_and_the_releases_that_change_the_numbers():
    import mujoco
    import numpy as np

    from harness.trials.results import machine

    found = machine()
    assert found["packages"]["mujoco"] == mujoco.__version__ and found["packages"]["numpy"] == np.__version__
    assert found["cpu_model"] and found["cpus"] >= 1
    assert "pinned" in found["arithmetic"] and set(found["arithmetic"]["cpu_flags"]) <= {
        "avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16"}


def test_the_progress_total_expects_the_owed_successes_at_the_rate_seen():
    from harness.trials import protocols
    from harness.trials.campaign import estimated_total
    from harness.trials.runner import SetSpec

    protocol = protocols.load("smoke")  # 2 objects x 2 successes, at most 12 attempts
    spec = SetSpec(protocol, "random", "three-finger", "known", 0)
    assert estimated_total([spec], rows=0, successes=0, planned=4) == 4
    assert estimated_total([spec], rows=10, successes=2, planned=4) == 12  # 2 owed at 20 %: 10 more, capped at 12
    assert estimated_total([spec], rows=10, successes=4, planned=4) == 10


def test_a_learned_policy_plans_with_one_torch_thread_whatever_the_workers(tmp_path, monkeypatch):
    """Two threads split a network's arithmetic otherwise than one and flip its near-tied choices, so every set
    (in process or on a worker) sets the same count once its policy has loaded torch."""
    from types import SimpleNamespace

    import policies.registry

    threads: list[int] = []
    monkeypatch.setitem(sys.modules, "torch", SimpleNamespace(set_num_threads=threads.append))
    monkeypatch.setattr(policies.registry, "make_policy", lambda name, **_: name)

    class Runner:
        def __init__(self, spec, out, factory, on_row, snapshots):
            self.factory, self.rows_path = factory, out / "rows.csv"

        def run(self):
            assert self.factory() == "affga"

    monkeypatch.setattr(runner, "SetRunner", Runner)
    runner.run_set(SetSpec(protocols.load("smoke"), "affga", "three-finger", "known", 0), tmp_path)
    assert threads == [runner.POLICY_THREADS] == [1]
