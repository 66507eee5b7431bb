"""A learned policy's width factor, chosen in physics on the training objects and written on its card.

A network can predict widths that are systematically too narrow: a jaw then lands on the object and
eq. 11 of paper A refuses the grasp, or the descent is blocked. Each factor in turn runs the same
trials (``single`` and ``clutter5`` on the ``train`` objects, on a seed no reported table uses,
with a reduced quota), and the factor with the highest headline rate (every step counts) becomes
the card's ``widen``, with every factor's figures beside it. The ``unknown`` objects never take
part, so the choice leaks nothing about them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.contract import HarnessError
from harness.files import atomic_write
from harness.trials.protocols import load
from harness.trials.results import git_commit, pooled
from harness.trials.runner import SetSpec

CALIBRATION_SEED = 101
"""The evaluation stream's seed of the calibration trials: not the physics check's (100) nor a table's."""


@dataclass(frozen=True)
class WidthCalibration:
    factors: tuple[float, ...] = (0.7, 0.85, 1.0, 1.15, 1.3, 1.45)
    protocols: tuple[str, ...] = ("single", "clutter5")
    group: str = "train"
    seed: int = CALIBRATION_SEED
    successes_per_object: int = 3
    max_attempts: int = 150
    max_attempts_per_object: int = 10

    def __post_init__(self) -> None:
        if not self.factors or not all(f > 0 for f in self.factors):
            raise HarnessError(f"width factors must be positive, got {list(self.factors)}")
        if len(set(self.factors)) != len(self.factors):
            raise HarnessError(f"width factors must differ, got {list(self.factors)}")

    @property
    def overrides(self) -> dict[str, str]:
        return {"successes_per_object": str(self.successes_per_object), "max_attempts": str(self.max_attempts),
                "max_attempts_per_object": str(self.max_attempts_per_object)}


def calibration_specs(policy: str, grippers: tuple[str, ...], weights: Path, factor: float,
                      calibration: WidthCalibration) -> list[SetSpec]:
    """One factor's sets: every protocol with every gripper the policy is reported with."""
    options = (("weights", str(weights)), ("widen", f"{factor:g}"))
    return [SetSpec(load(name, calibration.overrides), policy, gripper, calibration.group, calibration.seed,
                    run_id=f"widen-{policy}-{factor:g}", policy_options=options)
            for gripper in grippers for name in calibration.protocols]


def choose(figures: dict[str, dict]) -> str:
    """The factor with the highest headline; a tie goes to the factor nearest 1 (the network's own widths)."""
    return max(figures, key=lambda f: (figures[f]["headline"], -abs(float(f) - 1.0)))


def calibrate(policy: str, grippers: tuple[str, ...], weights: Path, out: Path,
              calibration: WidthCalibration = WidthCalibration(), workers: int = 1, resume: bool = False,
              command: str = "") -> dict:
    """Run every factor's trials (``out/widen-F/``; ``resume`` continues them), choose, and write
    ``widen`` and ``widen_calibration`` on the card beside ``weights``. Returns the calibration record."""
    from harness.trials.campaign import run_campaign

    card_path = weights.with_suffix(".card.json")
    if not card_path.is_file():
        raise HarnessError(f"{weights} has no card ({card_path.name}): calibrate weights that training wrote")
    figures: dict[str, dict] = {}
    for factor in calibration.factors:
        folder = out / f"widen-{factor:g}"
        result = run_campaign(calibration_specs(policy, grippers, weights, factor, calibration), folder,
                              workers=workers, resume=resume)
        summary, figure = result.summary, pooled(result.summary)
        figures[f"{factor:g}"] = {**figure, "headline": round(figure["headline"], 4),
                                  "by_set": {f"{row.protocol} / {row.gripper}": round(float(row.success_rate), 4)
                                             for row in summary.itertuples()}}
    chosen = choose(figures)
    record = {"chosen": float(chosen), "by_widen": figures, "grippers": list(grippers), "command": command,
              "git_commit": git_commit(), "calibration": asdict(calibration),
              "selected_by": "headline success rate (every step counts), pooled over the protocols and grippers"}
    record = json.loads(json.dumps(record))  # as the card will hold it
    card = json.loads(card_path.read_text())
    card["widen"], card["widen_calibration"] = float(chosen), record
    atomic_write(card_path, json.dumps(card, indent=2) + "\n")
    return record
