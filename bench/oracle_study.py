"""What makes an oracle grasp fail: rehearse many of its candidates per step and log their features.

Each step of the study runs the oracle's ranking (its cost alone), rehearses the first ``top`` (4,
``--top``) candidates the conversion would execute and ``sampled`` (4, ``--sampled``) more drawn from
the next ``deep`` (120), and writes one JSON line per rehearsed candidate (its terms, ``descent_m``: how
far below its grasp point's surface its TCP comes down, and the outcome). The step then executes the
oracle's own choice (the cost's first, shallow ones after the others), so the scenes evolve as under the
geometric oracle. The lines are
what the oracle's success score (:mod:`policies.oracle_score`) is fitted to (``--fit --write``); the
study runs at seeds no table uses. Run it into an empty ``--out``: a resumed set would log its
interrupted step twice.

    python bench/oracle_study.py --out /tmp/study --shard 0/2 --groups train known unknown &
    python bench/oracle_study.py --out /tmp/study --shard 1/2 --groups train known unknown
    python bench/oracle_study.py --out /tmp/study --fit --write policies/weights/oracle_score.json
    python bench/oracle_study.py --out results/reference/oracle_study --compare hand   # other terms, held out
    python bench/oracle_study.py --out STUDY --axes MORE_STUDY --write F   # success by elongation, closing axis
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import gzip
import json
import math
import os
import sys
from collections import Counter
from pathlib import Path
from typing import ClassVar

import numpy as np

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation
from harness.files import atomic_write
from harness.trials.protocols import load
from harness.trials.results import git_commit
from harness.trials.runner import SetSpec, run_set
from policies import registry
from policies.oracle import OraclePolicy, deep_first
from policies.oracle_score import FEATURES, SuccessScore

STUDY_SEEDS = (201, 202, 203)
QUOTA = {"successes_per_object": "3", "max_attempts_per_object": "12", "max_attempts": "150"}


class StudyPolicy(OraclePolicy):
    """The oracle's own ranking (its cost alone), rehearsing as it goes."""

    name = "oracle-study"
    log: Path | None = None
    top, sampled, deep = 4, 4, 120
    context: ClassVar[dict[str, str]] = {}

    def __init__(self) -> None:
        super().__init__(score="geometric")

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        found, order = self.candidates(observation, jaws, ground_truth)
        assert ground_truth is not None and ground_truth.rehearse is not None
        executable: list[int] = []
        descent: list[float] = []
        for index, below in self.converted(found, order, ground_truth):  # the cost's order, shallow ones too
            executable.append(index)
            descent.append(below)
            if len(executable) >= self.top + (self.deep if self.sampled else 0):
                break
        if not executable:
            return []
        pick_rng = np.random.default_rng(len(found) * 7919 + len(executable))
        rest = list(range(self.top, len(executable)))
        drawn = pick_rng.choice(rest, min(self.sampled, len(rest)), replace=False).tolist() if rest else []
        chosen = list(range(min(self.top, len(executable)))) + sorted(drawn)
        lines = []
        for rank in chosen:
            index = executable[rank]
            result = ground_truth.rehearse(found.grasp(index))
            line = {**self.context, "rank": rank, "object": ground_truth.names[int(found.obj[index])],
                    "cost": float(found.cost[index]), "outcome": result.outcome, "success": result.success,
                    "descent_m": descent[rank] if math.isfinite(descent[rank]) else None,
                    **{name: float(values[index]) for name, values in found.terms.items()}}
            lines.append(json.dumps(line))
        if self.log is not None:
            with self.log.open("a") as handle:
                handle.write("\n".join(lines) + "\n")
        first = next(deep_first(zip(executable, descent, strict=True)))  # as the oracle would choose
        return [found.grasp(first, 1.0)]


def specs(groups: tuple[str, ...], seeds: tuple[int, ...] = STUDY_SEEDS) -> list[SetSpec]:
    """Table V's clutter protocols at seeds no table uses: the parallel jaw at every study seed, three
    fingers at the first two."""
    return [SetSpec(load(protocol, QUOTA), StudyPolicy.name, gripper, group, seed, run_id="oracle-study")
            for group in groups for gripper, these in (("parallel", seeds), ("three-finger", seeds[:2]))
            for protocol in ("clutter10", "clutter5") for seed in these]


def run(out: Path, shard: int, shards: int, groups: tuple[str, ...], grippers: tuple[str, ...],
        top: int = StudyPolicy.top, sampled: int = StudyPolicy.sampled, seeds: tuple[int, ...] = STUDY_SEEDS,
        label: str = "") -> None:
    """``top``: the first candidates rehearsed at every step; ``sampled``: how many more are drawn from
    the next ``deep`` (0: none, and the screening goes no deeper); ``label`` starts the names of the shard's
    files, so that a study at other seeds can join an earlier one in its folder."""
    registry.BUILTIN[StudyPolicy.name] = StudyPolicy
    StudyPolicy.top, StudyPolicy.sampled = top, sampled
    out.mkdir(parents=True, exist_ok=True)
    record = {"git_commit": git_commit(), "command": "python bench/oracle_study.py " + " ".join(sys.argv[1:]),
              "top": top, "sampled": sampled, "deep": StudyPolicy.deep, "seeds": list(seeds)}
    manifest = out / f"manifest-{label}{shard}.json"
    if manifest.exists():
        raise SystemExit(f"{manifest} exists: a study runs into an empty folder, or under another --label")
    atomic_write(manifest, json.dumps(record, indent=1).encode())
    StudyPolicy.log = out / f"candidates-{label}{shard}.jsonl"
    for number, spec in enumerate(s for s in specs(groups, seeds) if s.gripper in grippers):
        if number % shards != shard:
            continue
        StudyPolicy.context = {"protocol": spec.protocol.name, "gripper": spec.gripper, "group": spec.group,
                               "seed": str(spec.seed)}
        folder = out / spec.set_id
        folder.joinpath("sets").mkdir(parents=True, exist_ok=True)
        run_set(spec, folder)
        print(f"done {spec.set_id}", flush=True)


def read_lines(out: Path) -> list[dict]:
    """Every logged candidate, with ``step`` naming the plan call it came from (its rank 0 starts one)."""
    lines = []
    for path in sorted([*out.glob("candidates-*.jsonl"), *out.glob("candidates-*.jsonl.gz")]):
        step = -1
        with gzip.open(path, "rt") if path.suffix == ".gz" else path.open() as handle:
            for text in handle:
                if text.strip():
                    line = json.loads(text)
                    step += line["rank"] == 0
                    lines.append({**line, "step": f"{path.name.split('.')[0]}:{step}"})
    return lines


def study_lines(out: Path) -> list[dict]:
    """The lines of a study that logged every term the score reads (since ``descent_m``, 2f53d5b)."""
    lines = read_lines(out)
    if not lines:
        raise SystemExit(f"no study lines under {out}: run the study first")
    lacking = sorted({name for line in lines for name in FEATURES if name not in line})
    if lacking:
        raise SystemExit(f"the study under {out} did not log {', '.join(lacking)}: run the study again")
    return [{**line, "descent_m": math.nan if line["descent_m"] is None else line["descent_m"]} for line in lines]


def offline_choice(lines: list[dict], score: np.ndarray) -> float:
    """Success rate if each step executed its rehearsed candidate of the highest ``score``."""
    best: dict[str, tuple[float, bool]] = {}
    for line, value in zip(lines, score, strict=True):
        if line["step"] not in best or value > best[line["step"]][0]:
            best[line["step"]] = (float(value), bool(line["success"]))
    return float(np.mean([ok for _, ok in best.values()]))


def any_success(lines: list[dict]) -> float:
    """Success rate if each step had executed whichever of its rehearsed candidates succeeded, if any."""
    best: dict[str, bool] = {}
    for line in lines:
        best[line["step"]] = best.get(line["step"], False) or bool(line["success"])
    return float(np.mean(list(best.values())))


def held_out_scores(lines: list[dict], terms: dict[str, np.ndarray], success: np.ndarray,
                    features: tuple[str, ...], pools: list[np.ndarray] | None = None,
                    always_fitted: np.ndarray | None = None) -> np.ndarray:
    """Each line's score from a fit without its (group, seed): every such fold held out in turn, within
    each pool of lines (default: all of them, one pool) that is fitted apart. Lines in ``always_fitted``
    are in every fit and never scored (0)."""
    folds = np.array([f"{line['group']}-{line['seed']}" for line in lines])
    fitted = np.zeros(len(lines), bool) if always_fitted is None else always_fitted
    held_out = np.zeros(len(lines))
    for pool in pools if pools is not None else [np.ones(len(lines), bool)]:
        for fold in sorted(set(folds[pool & ~fitted])):
            train, test = (pool & (folds != fold)) | fitted, pool & (folds == fold) & ~fitted
            model = SuccessScore.fit({name: values[train] for name, values in terms.items()}, success[train],
                                     features=features)
            held_out[test] = model({name: values[test] for name, values in terms.items()})
    return held_out


def fit(out: Path, write: Path | None, command: str) -> dict:
    """Fit the success score to every logged rehearsal; check it with each (group, seed) held out in turn."""
    lines = study_lines(out)
    terms = {name: np.array([line[name] for line in lines], float) for name in FEATURES}
    success = np.array([line["success"] for line in lines], bool)
    held_out = held_out_scores(lines, terms, success, FEATURES)
    rank = -np.array([line["rank"] for line in lines], float)
    figures: dict = {"rehearsed": len(lines), "steps": len({line["step"] for line in lines}),
                     "outcomes": dict(Counter(line["outcome"] for line in lines).most_common())}
    top = -rank < OraclePolicy(score="geometric").rerank
    for gripper in sorted({line["gripper"] for line in lines}):
        mine = np.array([line["gripper"] == gripper for line in lines])
        chosen = [line for line, keep in zip(lines, mine, strict=True) if keep]
        first = [line for line, keep in zip(lines, mine & top, strict=True) if keep]
        figures[gripper] = {"cost_order": round(offline_choice(chosen, rank[mine]), 4),
                            "score_held_out": round(offline_choice(chosen, held_out[mine]), 4),
                            "score_held_out_first_rerank": round(offline_choice(first, held_out[mine & top]), 4),
                            "any_rehearsed": round(any_success(chosen), 4)}
    print(json.dumps(figures, indent=1))
    if write is not None:
        model = SuccessScore.fit(terms, success)
        groups = sorted({line["group"] for line in lines})
        seeds = sorted({int(line["seed"]) for line in lines})
        study = [json.loads(path.read_text()) for path in sorted(out.glob("manifest-*.json"))]
        model.card = {"fit_command": command, "data": str(out), "data_manifests": study,
                      "fitted_on": f"rehearsals of the oracle's candidates in clutter5 and clutter10 on the "
                                   f"{', '.join(groups)} objects at seeds {', '.join(map(str, seeds))}",
                      "git_commit": git_commit(), "study": {"seeds": seeds, "quota": QUOTA,
                                                            **_rehearsed(study)},
                      "offline": figures,
                      "offline_note": "success rate if each step of the study executed, of the candidates it "
                                      "rehearsed, the first in the cost's order (cost_order) or the highest "
                                      "scored by a fit without that step's group and seed (score_held_out; "
                                      "_first_rerank: among the first rerank only, as the oracle does)"}
        atomic_write(write, (json.dumps(model.to_json(), indent=None) + "\n").encode())
        print(f"wrote {write}")
    return figures


def _rehearsed(manifests: list[dict]) -> dict:
    """What each step of the study rehearsed, from its manifests (older ones did not say: the defaults)."""
    said = {(m.get("top", StudyPolicy.top), m.get("sampled", StudyPolicy.sampled), m.get("deep", StudyPolicy.deep))
            for m in manifests}
    if len(said) != 1:
        raise SystemExit(f"the study's shards rehearsed differently: {sorted(said)}")
    top, sampled, deep = said.pop()
    return {"top": top, "sampled": sampled, "deep": deep}


def compare(out: Path, variant: str) -> dict:
    """Whether more than the oracle's terms would choose better: the held-out check of :func:`fit` (each
    group and seed held out in turn; the best scored of a step's first ``rerank`` rehearsed candidates)
    for the shipped terms (``shipped``), with the hand as a term (``hand``), one score per hand
    (``per-hand``) or the object's name as terms (``objects``, one indicator per object)."""
    lines = study_lines(out)
    names = sorted({line["object"] for line in lines})
    extra: dict[str, np.ndarray] = {}
    if variant == "hand":
        extra["parallel"] = np.array([line["gripper"] == "parallel" for line in lines], float)
    if variant == "objects":
        extra.update({f"object={name}": np.array([line["object"] == name for line in lines], float)
                      for name in names})
    features = (*FEATURES, *extra)
    terms = {**{name: np.array([line[name] for line in lines], float) for name in FEATURES}, **extra}
    success = np.array([line["success"] for line in lines], bool)
    hands = np.array([line["gripper"] for line in lines])
    pools = [hands == hand for hand in sorted(set(hands))] if variant == "per-hand" else None
    held_out = held_out_scores(lines, terms, success, features, pools)
    top = np.array([line["rank"] for line in lines]) < OraclePolicy(score="geometric").rerank
    figures: dict[str, str | float] = {"variant": variant}
    for hand in sorted(set(hands)):
        first = (hands == hand) & top
        figures[hand] = round(offline_choice([line for line, keep in zip(lines, first, strict=True) if keep],
                                             held_out[first]), 4)
    print(json.dumps(figures))
    return figures


OFFSET_BINS_M = (0.0, 0.005, 0.01, 0.015, 0.02, 0.03, 0.05)
"""Lower edges of the distance bins (the last runs on)."""


def offsets(out: Path, write: Path | None):
    """Rehearsed success by hand and by how far the grasp point lies from the object's centre of mass:
    how far from it a label may put a grasp."""
    import pandas as pd

    frame = pd.DataFrame(read_lines(out))
    frame["offset_from_mm"] = np.rint(1000 * _lower_edge(frame["offset_m"], OFFSET_BINS_M)).astype(int)
    return _show(frame.groupby(["gripper", "offset_from_mm"]).agg(
        rehearsals=("success", "size"), success=("success", "mean"),
        dropped=("outcome", lambda outcome: (outcome == "dropped").mean())), write)


def _lower_edge(values, edges: tuple[float, ...]) -> np.ndarray:
    """The lower edge of the bin each value falls in (the last bin runs on)."""
    return np.array(edges)[np.digitize(values, edges) - 1]


def _show(table, write: Path | None):
    """A grouped table, rounded, printed and written to ``write`` if given."""
    table = table.round(4).reset_index()
    if write is not None:
        table.to_csv(write, index=False)
    print(table.to_string(index=False))
    return table


ELONGATION_BINS = (0.0, 1.3, 1.8, 3.0)
CLOSING_BINS = (0.0, 0.3, 0.7)
"""Lower edges of the elongation and closing-along-the-long-axis bins of :func:`axes` (the last run on)."""


def axes(outs: list[Path], write: Path | None):
    """Rehearsed success by hand, by how elongated the object is and by how far the jaws close along its long
    axis: what the oracle's ``along_weight`` rests on."""
    import pandas as pd

    frame = pd.DataFrame([line for out in outs for line in read_lines(out)])
    frame["elongation_from"] = _lower_edge(frame["elongation"], ELONGATION_BINS)
    frame["closing_along_from"] = _lower_edge(frame["closing_along_major"], CLOSING_BINS)
    return _show(frame.groupby(["gripper", "elongation_from", "closing_along_from"]).agg(
        rehearsals=("success", "size"), success=("success", "mean")), write)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--shard", default="0/1")
    parser.add_argument("--fit", action="store_true", help="fit the success score to what the study logged")
    parser.add_argument("--write", type=Path, default=None,
                        help="with --fit: write the score there; with --offsets or --axes: the table")
    parser.add_argument("--offsets", action="store_true",
                        help="success by hand and distance from the centre of mass, from what the study logged")
    parser.add_argument("--axes", nargs="*", type=Path, default=None, metavar="MORE",
                        help="success by hand, elongation and closing along the long axis, from what the study "
                             "(and the MORE studies) logged")
    parser.add_argument("--compare", choices=["shipped", "hand", "per-hand", "objects"],
                        help="the held-out check of a score with other terms than the oracle's (see compare())")
    parser.add_argument("--groups", nargs="+", default=["train"])
    parser.add_argument("--top", type=int, default=StudyPolicy.top, help="the first candidates rehearsed at every step")
    parser.add_argument("--sampled", type=int, default=StudyPolicy.sampled,
                        help="candidates rehearsed per step beyond the first --top, drawn from the next 120 (0: none)")
    parser.add_argument("--grippers", nargs="+", default=["parallel", "three-finger"])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(STUDY_SEEDS),
                        help="the parallel jaw at each, three fingers at the first two (none a table uses)")
    parser.add_argument("--label", default="", help="starts the names of the shard's files (a second study's)")
    args = parser.parse_args()
    if args.offsets:
        offsets(args.out, args.write)
        return
    if args.axes is not None:
        axes([args.out, *args.axes], args.write)
        return
    if args.compare:
        compare(args.out, args.compare)
        return
    if args.fit:
        fit(args.out, args.write, "python bench/oracle_study.py " + " ".join(sys.argv[1:]))
        return
    shard, shards = (int(x) for x in args.shard.split("/"))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run(args.out, shard, shards, tuple(args.groups), tuple(args.grippers), args.top, args.sampled,
        tuple(args.seeds), args.label)


if __name__ == "__main__":
    main()
