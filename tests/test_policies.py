"""The policy registry, a third-party policy found through its entry point, and the baselines."""

from __future__ import annotations

from pathlib import Path

import pytest

from harness.contract import HarnessError
from harness.trials import protocols
from harness.trials.campaign import run_campaign
from harness.trials.results import FAILURE_TYPES
from harness.trials.runner import SetSpec
from policies import registry

EXAMPLE = Path(__file__).parent / "example_policy"


@pytest.fixture
def installed_example(tmp_path, monkeypatch):
    """Install the example package the way pip would leave it: a module and a dist-info with entry points."""
    dist = tmp_path / "example_grasp_policy-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: example-grasp-policy\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[harness.policies]\n"
                                           "tallest-point = example_grasp_policy:TallestPointPolicy\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(EXAMPLE))


def test_builtin_policies_are_registered():
    assert {"oracle", "random", "heuristic"} <= set(registry.available())
    with pytest.raises(HarnessError, match=r"unknown policy 'affga-typo'; available: .*heuristic"):
        registry.make_policy("affga-typo")


@pytest.mark.slow
def test_a_third_party_policy_runs_through_its_entry_point(installed_example, tmp_path):
    assert "tallest-point" in registry.available()
    protocol = protocols.load("smoke", {"max_attempts": "3"})
    result = run_campaign([SetSpec(protocol, "tallest-point", "three-finger", "known", 0)], tmp_path / "run",
                          show_progress=False)
    assert len(result.trials) == 3 and set(result.trials["policy"]) == {"tallest-point"}


@pytest.mark.slow
@pytest.mark.parametrize("gripper", ["three-finger", "parallel"])
@pytest.mark.parametrize("policy", ["oracle", "random", "heuristic"])
def test_every_policy_runs_end_to_end_in_smoke(tmp_path, policy, gripper):
    protocol = protocols.load("smoke", {"max_attempts": "4"})
    result = run_campaign([SetSpec(protocol, policy, gripper, "known", 0)], tmp_path / "run", show_progress=False)
    assert 1 <= len(result.trials) <= 4
    assert set(result.trials["outcome"]) <= {"success", *FAILURE_TYPES} - {"invalid", "policy_error"}


def test_policies_command_lists_them(capsys):
    from harness.cli import main

    assert main(["policies"]) == 0
    out = capsys.readouterr().out
    assert "oracle" in out and "ground truth" in out and "heuristic" in out
