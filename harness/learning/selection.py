"""The kept epoch is chosen by what the network does in physics, not by an image metric.

The image metric (top-1 grasp correct on held-out scenes) ranked the first AFFGA-Net's epochs 58 %,
then 32-38 %, while the held-out loss kept falling: on 60 scenes it says little about grasping. Here
every epoch runs a fixed, small set of trials with the tables' own runner and success rule: ``single``
and ``clutter5`` on the ``train`` objects, on a seed no reported table uses, with each object's quota
cut to one success, five steps at most per object (so that one hard object cannot fill it) and a cap
on the steps. Its headline rate (every step counts) picks the epoch.
``unknown`` objects never take part, so choosing the epoch leaks nothing about them.

A check of 50-80 steps picks among noisy figures, and the epoch it rates best is partly the one that was
lucky on its trials: GG-CNN's kept epoch read 92.6 % of 54 steps there and 76.5 % of 187 in the width
calibration that followed. :class:`Recheck` therefore runs the best few epochs again on fresh trials (other
seeds, a larger quota, the piles of ten as well) and keeps the one that does best there.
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
RECHECK_SEED = 200
"""The first seed of the recheck: neither the check's (100), a calibration's (101 upward) nor a table's."""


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
    return {**figures_of(summary), "check": asdict(check)}


def figures_of(summary) -> dict:
    """A selection's figures from its summary: the pooled headline with its counts, and each protocol's rate
    (pooled over its seeds)."""
    return {**pooled(summary),
            "by_protocol": dict(zip(summary["protocol"], summary["success_rate"].round(4), strict=True))}


@dataclass(frozen=True)
class Recheck:
    """The second stage of the selection: the ``top`` epochs of the check, each run again on trials the
    check never saw, with the calibrations' quota (three successes per object); the best headline wins."""

    top: int = 0
    """How many of the check's best epochs run again (0: none; the check alone keeps the epoch)."""
    seeds: int = 2
    """Consecutive seeds from :data:`RECHECK_SEED` each protocol runs at."""
    steps: int = 150
    """Steps per protocol and seed."""
    protocols: tuple[str, ...] = ("single", "clutter5", "clutter10")
    group: str = "train"
    successes_per_object: int = 3
    attempts_per_object: int = 10

    def describe(self) -> str:
        return (f"then the check's best {self.top} epochs run again on {', '.join(self.protocols)} on the "
                f"{self.group!r} objects at evaluation seeds {RECHECK_SEED}-{RECHECK_SEED + self.seeds - 1}, "
                f"{self.successes_per_object} successes per object, at most {self.attempts_per_object} steps per "
                f"object and {self.steps} per set: the best headline rate there (every step counts) is kept")


def recheck(kind: str, gripper: str, weights: dict[int, Path], out: Path, check: Recheck, workers: int = 1,
            progress: bool = True) -> dict[int, dict]:
    """Run each epoch's weights (``{epoch: path}``) on the recheck's trials, in ``out/epoch-N`` (an
    interrupted recheck continues where it stopped); return each epoch's pooled figures and protocol
    rates (pooled over the seeds)."""
    from harness.trials.campaign import run_campaign

    overrides = {"successes_per_object": str(check.successes_per_object), "max_attempts": str(check.steps),
                 "max_attempts_per_object": str(check.attempts_per_object)}
    figures: dict[int, dict] = {}
    for epoch, path in weights.items():
        specs = [SetSpec(load(name, overrides), kind, gripper, check.group, seed, run_id=f"recheck-{kind}-{epoch}",
                         policy_options=(("weights", str(path)),))
                 for name in check.protocols for seed in range(RECHECK_SEED, RECHECK_SEED + check.seeds)]
        folder = out / f"epoch-{epoch}"
        result = run_campaign(specs, folder, workers=workers, resume=(folder / "manifest.json").exists(),
                              show_progress=progress)
        figures[epoch] = figures_of(result.summary)
        if progress:
            print(f"recheck of epoch {epoch}: {100 * figures[epoch]['headline']:.1f} % of "
                  f"{figures[epoch]['steps']} steps", flush=True)
    return figures
