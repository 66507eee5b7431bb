"""A learned policy's read-out settings, chosen in physics on the training objects and written on its card.

Six options of the network policies are calibrated this way:

- ``widen``, a factor on every predicted width. A network can predict widths that are systematically
  too narrow: a jaw then lands on the object and eq. 11 of paper A refuses the grasp, or the descent
  is blocked.
- ``blur``, the standard deviation (pixels) of the Gaussian blur on the confidence map before its
  pixels are ranked. The released codes blur with 1 (AFFGA-Net) or 2 px (GG-CNN). A wider blur ranks a
  pixel by its neighbourhood, so the first candidates lie inside a confident region rather than at
  its edge, where the jaws have least room.
- ``wider``, the factor of a wider copy that follows each candidate at the same pixel, so that a grasp
  eq. 11 refuses because a jaw would land on the object is tried wider before the next pixel.
- ``angles``, how many distinct angles are read at each pixel (the networks with angle bins): a grasp
  whose best angle sets a jaw on a neighbour may be free turned the other way.
- ``centre``, 1 to rank each confident region's pixels from its centre outwards (0: by their own
  confidence): a parallel jaw holds a part best through its centre of mass.
- ``deeper``, N to have the harness execute a grasp whose descent something other than the floor stops
  within N depth steps of the surface only where no later candidate comes down deeper (0: the first that
  converts; 10: every grasp stopped short of the full descent). The parallel jaw's pads pinching an
  object's top let it go, and so does a jaw that lands on an object's own narrow end; a hand opened wide
  and taken deeper meets more on the way down.

Each value in turn runs the same trials (by default ``single`` and ``clutter5`` on the ``train`` objects,
on a seed no reported table uses, with a reduced quota; ``protocols`` and ``seeds`` widen them), with
the card's other settings and, for the read-out's settings, without the policy's fallback to the
released read-out (so that each value is measured alone; ``deeper`` chooses among every candidate the
policy proposes, the fallback's too, and is measured with it, as the tables run it), and the value
with the highest headline rate (every step counts) goes on the card, with every value's figures
beside it, unless it beats the neutral value (no change to the network's read-out) by no more than
its standard error. ``per_hand`` also chooses a value for each hand from its own trials (``OPTION_by_hand``
on the card; the policy reads the value of the hand it plans for): the parallel jaw and the
three-fingered hand need not want the same read-out; on one hand alone it sets that hand's value and no
other. The ``unknown`` objects never take part, so the choice leaks nothing about them.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from harness.contract import HarnessError
from harness.files import atomic_write
from harness.sim.grippers import GRIPPERS
from harness.trials.protocols import load
from harness.trials.results import git_commit, pooled
from harness.trials.runner import SetSpec
from policies.learned import READ_OUT, check_setting

CALIBRATION_SEED = 101
"""The evaluation stream's seed of the calibration trials: not the physics check's (100) nor a table's."""

TRIED: dict[str, tuple[float, ...]] = {"widen": (0.7, 0.85, 1.0, 1.15, 1.3, 1.45), "blur": (1.0, 2.0, 4.0, 6.0, 8.0),
                                       "wider": (1.0, 1.25, 1.5, 1.75), "angles": (1.0, 2.0, 3.0),
                                       "centre": (0.0, 1.0), "deeper": (0.0, 1.0)}
"""The options a calibration chooses, with the values it tries unless told others."""


@dataclass(frozen=True)
class Calibration:
    option: str = "widen"
    values: tuple[float, ...] = ()
    """The values to try; empty: the option's :data:`TRIED`."""
    protocols: tuple[str, ...] = ("single", "clutter5")
    """The trials each value runs: ``clutter10`` beside them, and more ``seeds``, show a value more pile states."""
    group: str = "train"
    seed: int = CALIBRATION_SEED
    seeds: int = 1
    """How many consecutive seeds from ``seed`` each protocol runs at (one set each)."""
    successes_per_object: int = 3
    max_attempts: int = 150
    max_attempts_per_object: int = 10
    full_quota: bool = False
    """Run each protocol at its own quota (the tables'), not the reduced one above."""

    def __post_init__(self) -> None:
        if self.option not in TRIED:
            raise HarnessError(f"calibration option must be one of {', '.join(TRIED)}, got {self.option!r}")
        if not self.values:
            object.__setattr__(self, "values", TRIED[self.option])
        for value in self.values:
            check_setting(self.option, value, "calibration values")
        if len(set(self.values)) != len(self.values):
            raise HarnessError(f"{self.option} values must differ, got {list(self.values)}")
        if self.seeds < 1:
            raise HarnessError(f"calibration seeds must be at least 1, got {self.seeds}")
        if not self.protocols or len(set(self.protocols)) != len(self.protocols):
            raise HarnessError(f"calibration protocols must be named, each once, got {list(self.protocols)}")

    @property
    def overrides(self) -> dict[str, str]:
        if self.full_quota:
            return {}
        return {"successes_per_object": str(self.successes_per_object), "max_attempts": str(self.max_attempts),
                "max_attempts_per_object": str(self.max_attempts_per_object)}


def calibration_specs(policy: str, grippers: tuple[str, ...], weights: Path, value: float,
                      calibration: Calibration) -> list[SetSpec]:
    """One value's sets: every protocol with every gripper the policy is reported with."""
    options: tuple[tuple[str, str], ...] = (("weights", str(weights)), (calibration.option, f"{value:g}"))
    if calibration.option in READ_OUT:
        options += (("fallback", "0"),)  # the read-out alone; deeper chooses among all a policy proposes
    return [SetSpec(load(name, calibration.overrides), policy, gripper, calibration.group, seed,
                    run_id=f"{calibration.option}-{policy}-{value:g}", policy_options=options)
            for gripper in grippers for name in calibration.protocols
            for seed in range(calibration.seed, calibration.seed + calibration.seeds)]


MARGIN_SE = 1.0
"""How many standard errors of the difference a value must beat the neutral one by to replace it."""


def choose(figures: dict[str, dict], neutral: float = 1.0, margin_se: float = MARGIN_SE) -> str:
    """The value with the highest headline; a tie goes to the value nearest ``neutral`` (the network's
    own widths, the released code's blur, no wider copies). The neutral value, when tried, stays unless
    the best beats it by more than ``margin_se`` standard errors of the difference of two proportions:
    on about 160 steps a value, a calibration otherwise follows its sampling noise (GG-CNN's wider copies
    won it by 1.9 points and lost Table V by 3.1)."""
    best = max(figures, key=lambda f: (figures[f]["headline"], -abs(float(f) - neutral)))
    base = next((f for f in figures if float(f) == neutral), None)
    if base is None or base == best:
        return best

    def variance(figure: dict) -> float:
        steps = figure.get("steps", 0)
        return figure["headline"] * (1 - figure["headline"]) / steps if steps else 0.0

    error = (variance(figures[best]) + variance(figures[base])) ** 0.5
    return best if figures[best]["headline"] - figures[base]["headline"] > margin_se * error else base


def calibrate(policy: str, grippers: tuple[str, ...], weights: Path, out: Path,
              calibration: Calibration = Calibration(), workers: int = 1, resume: bool = False,
              command: str = "", neutral: float = 1.0, per_hand: bool = False) -> dict:
    """Run every value's trials (``out/OPTION-VALUE/``; ``resume`` continues them), choose, and write
    the choice on the card beside ``weights`` (:func:`with_choice`). Returns the calibration record."""
    from harness.trials.campaign import run_campaign

    card_path = weights.with_suffix(".card.json")
    if not card_path.is_file():
        raise HarnessError(f"{weights} has no card ({card_path.name}): calibrate weights that training wrote")
    option, figures, commit = calibration.option, {}, git_commit()  # the code the trials start on
    hands: dict[str, dict[str, dict]] = {gripper: {} for gripper in grippers}
    for value in calibration.values:
        folder = out / f"{option}-{value:g}"
        result = run_campaign(calibration_specs(policy, grippers, weights, value, calibration), folder,
                              workers=workers, resume=resume)
        summary, figure = result.summary, pooled(result.summary)
        figures[f"{value:g}"] = {**figure, "headline": round(figure["headline"], 4),
                                 "by_set": {f"{row.protocol} / {row.gripper}": round(float(row.success_rate), 4)
                                            for row in summary.itertuples()}}  # pooled over the seeds
        for gripper, figures_of_hand in hands.items():
            figures_of_hand[f"{value:g}"] = pooled(summary[summary["gripper"] == gripper])
    chosen = choose(figures, neutral)
    card = json.loads(card_path.read_text())
    record = {"chosen": float(chosen), f"by_{option}": figures, "grippers": list(grippers), "command": command,
              "git_commit": commit, "calibration": asdict(calibration),
              "with": {key: card[key] for name in TRIED if name != option
                       for key in (name, f"{name}_by_hand") if key in card},
              "selected_by": "headline success rate (every step counts), pooled over the protocols and grippers; "
                             f"the neutral value {neutral:g} stays unless beaten by more than {MARGIN_SE:g} "
                             "standard error of the difference"}
    if per_hand:
        record["by_hand"] = {gripper: {"chosen": float(choose(figures_of_hand, neutral)),
                                       "headline": {v: round(f["headline"], 4) for v, f in figures_of_hand.items()},
                                       "steps": {v: f["steps"] for v, f in figures_of_hand.items()}}
                             for gripper, figures_of_hand in hands.items()}
    if (end := git_commit()) != commit:  # the checkout changed while the trials ran: say so
        record["git_commit_at_end"] = end
    record = json.loads(json.dumps(record))  # as the card will hold it
    atomic_write(card_path, json.dumps(with_choice(card, option, record), indent=2) + "\n")
    return record


def with_choice(card: dict, option: str, record: dict) -> dict:
    """``card`` with a calibration ``record`` of ``option`` written on it.

    A calibration of every hand sets the global value (and, per hand, ``OPTION_by_hand``; without,
    any earlier one goes). A per-hand calibration of some hands sets only their entries of
    ``OPTION_by_hand`` and their records ``OPTION_calibration_HAND``: the global value, which the
    other hands read, stays as it was.
    """
    card = dict(card)
    by_hand = {gripper: entry["chosen"] for gripper, entry in record.get("by_hand", {}).items()}
    if by_hand and set(record["grippers"]) != set(GRIPPERS):
        card[f"{option}_by_hand"] = {**card.get(f"{option}_by_hand", {}), **by_hand}
        card.update({f"{option}_calibration_{gripper}": record for gripper in by_hand})
        return card
    for key in [f"{option}_by_hand", *(f"{option}_calibration_{gripper}" for gripper in GRIPPERS)]:
        card.pop(key, None)
    card[option], card[f"{option}_calibration"] = record["chosen"], record
    if by_hand:
        card[f"{option}_by_hand"] = by_hand
    return card
