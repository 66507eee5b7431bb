"""Would the oracle choose better if its score knew how far each grasp comes down? An offline check on a study.

The study must have been run since the study lines carry ``descent_m`` (``bench/oracle_study.py``). For
each hand, and for the first 4 and 8 rehearsed candidates of every step, it gives the success rate the
steps would have had if each had executed its best candidate by each of these scores:
- the cost's order;
- the cost's order with shallow candidates last (the TCP not below the grasp point);
- the shipped score (the oracle's order; fitted to this study if it is the one the card names, so in sample);
- the shipped score with shallow candidates last;
- a score refitted without ``descent_m``;
- a score refitted on every term the shipped one reads.
The two refits are held out: each group and seed in turn is scored by a score fitted without it.

    python bench/descent_term.py --study results/reference/bench/shallow_grasps/study --out offline.json

With ``--more``, a second study at other seeds instead: how the shipped score chooses on steps it was
not fitted to, and whether a fit to both studies would choose better there.
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import json
from pathlib import Path

import numpy as np
from oracle_study import any_success, held_out_scores, offline_choice, study_lines

from policies.oracle import SHALLOW_BELOW_M
from policies.oracle_score import DEFAULT_PATH, FEATURES, SuccessScore

WITHOUT_DESCENT = tuple(name for name in FEATURES if name != "descent_m")
LAST = 1000.0
"""Taken off a shallow candidate's score: more than any score spans, so it comes after every other."""


def choices(study: Path) -> list[dict]:
    lines = study_lines(study)
    terms = {name: np.array([line[name] for line in lines], float) for name in FEATURES}
    success = np.array([line["success"] for line in lines], bool)
    rank = np.array([line["rank"] for line in lines])
    shallow = terms["descent_m"] <= SHALLOW_BELOW_M
    shipped = SuccessScore.load(DEFAULT_PATH)(terms)
    scores = {"cost": -rank.astype(float), "cost, shallow last": -rank - LAST * shallow,
              "shipped": shipped, "shipped, shallow last": shipped - LAST * shallow,
              "refit without descent": held_out_scores(lines, terms, success, WITHOUT_DESCENT),
              "refit": held_out_scores(lines, terms, success, FEATURES)}
    return _rows(lines, scores, (4, 8))


def unseen(study: Path, more: Path) -> list[dict]:
    """On the steps of ``more``, a study at seeds the shipped score was not fitted to: the cost's order, the
    shipped score, and a score fitted to ``study`` and ``more`` without the step's group and seed (would
    twice the rehearsals choose better?)."""
    first, second = study_lines(study), study_lines(more)
    terms = {name: np.array([line[name] for line in first + second], float) for name in FEATURES}
    success = np.array([line["success"] for line in first + second], bool)
    refit = held_out_scores(first + second, terms, success, FEATURES,
                            always_fitted=np.arange(len(first) + len(second)) < len(first))
    ours = {name: values[len(first):] for name, values in terms.items()}
    rank = np.array([line["rank"] for line in second])
    scores = {"cost": -rank.astype(float), "shipped": SuccessScore.load(DEFAULT_PATH)(ours),
              "refit on both, held out": refit[len(first):]}
    return _rows(second, scores, (int(rank.max()) + 1,))


def _rows(lines: list[dict], scores: dict[str, np.ndarray], firsts: tuple[int, ...]) -> list[dict]:
    """Per hand and for each number of first candidates: the success rate had each step executed its best
    by each score, and by any of them."""
    rank = np.array([line["rank"] for line in lines])
    hands = np.array([line["gripper"] for line in lines])
    rows = []
    for hand in ("parallel", "three-finger"):
        for first in firsts:
            kept = (hands == hand) & (rank < first)
            chosen = [line for line, keep in zip(lines, kept, strict=True) if keep]
            rows.append({"hand": hand, "rerank": first, "steps": len({line["step"] for line in chosen}),
                         **{name: round(offline_choice(chosen, score[kept]), 4) for name, score in scores.items()},
                         "any of them": round(any_success(chosen), 4)})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", type=Path, required=True)
    parser.add_argument("--more", type=Path, help="a study at other seeds (the shipped score, a refit on both)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    rows = unseen(args.study, args.more) if args.more else choices(args.study)
    for row in rows:
        print(row)
    args.out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
