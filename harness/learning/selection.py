"""The kept epoch is chosen by what the network does in physics, not by an image metric.

The image metric (top-1 grasp correct on held-out scenes) ranked the first AFFGA-Net's epochs 58 %,
then 32-38 %, while the held-out loss kept falling: on 60 scenes it says little about grasping. Here
every epoch runs a fixed, small set of trials with the tables' own runner and success rule: ``single``
and ``clutter5`` on the ``train`` objects, on a seed no reported table uses, with each object's quota
cut to one success, five steps at most per object (so that one hard object cannot fill it) and a cap
on the steps. Its headline rate (every step counts) picks the epoch.
``unknown`` objects never take part, so choosing the epoch leaks nothing about them.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.trials.protocols import load
from harness.trials.results import assemble_trials, pooled, summarize
from harness.trials.runner import SetRunner, SetSpec

VALIDATION_SEED = 100
"""The evaluation stream's seed of the selection trials; the reported tables run seeds 0 upward."""


@dataclass(frozen=True)
class PhysicsCheck:
    protocols: tuple[str, ...] = ("single", "clutter5")
    group: str = "train"
    seed: int = VALIDATION_SEED
    steps: int = 40
    """Steps per protocol."""
    attempts_per_object: int = 5
    """Steps an object may take before it is retired: one hard object must not fill the check."""

    def describe(self) -> str:
        return (f"headline success rate (every step counts) of {' and '.join(self.protocols)} on the "
                f"{self.group!r} objects, evaluation seed {self.seed}, one success per object, at most "
                f"{self.attempts_per_object} steps per object and {self.steps} steps each")


def physics_check(kind: str, network, device, gripper: str, out: Path, check: PhysicsCheck = PhysicsCheck()) -> dict:
    """Run the check's trials with a network in memory; rows go to ``out/sets``. Returns the pooled
    headline rate with its counts and each protocol's rate."""
    from policies.learned import policy_for_network

    if out.exists():
        shutil.rmtree(out)  # a check interrupted mid-epoch is run again whole
    overrides = {"successes_per_object": "1", "max_attempts": str(check.steps),
                 "max_attempts_per_object": str(check.attempts_per_object)}
    specs = [SetSpec(load(name, overrides), kind, gripper, check.group, check.seed) for name in check.protocols]
    for spec in specs:
        SetRunner(spec, out, lambda: policy_for_network(kind, network, device)).run()
    summary = summarize(assemble_trials(out, [s.set_id for s in specs]), {s.protocol.name: s.protocol for s in specs})
    return {**pooled(summary),
            "by_protocol": dict(zip(summary["protocol"], summary["success_rate"].round(4), strict=True)),
            "check": asdict(check)}
