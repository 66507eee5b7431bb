"""What makes an oracle grasp fail: rehearse many of its candidates per step and log their features.

Each step of the study runs the oracle's ranking, rehearses the first ``--top`` candidates the
conversion would execute and ``--sampled`` more drawn from the next ``--deep``, and writes one JSON
line per rehearsed candidate (its cost terms, a few shape features, the outcome). The step then
executes the oracle's own choice, so the scenes evolve as under the oracle. The lines are what the
oracle's cost weights are fitted to (``--fit``); the study runs on the ``train`` objects at seeds no
table uses.

    python bench/oracle_study.py --out /tmp/study --shard 0/2 &
    python bench/oracle_study.py --out /tmp/study --shard 1/2
    python bench/oracle_study.py --out /tmp/study --fit
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
from typing import ClassVar

import numpy as np

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation
from harness.trials.protocols import load
from harness.trials.runner import SetSpec, run_set
from policies import registry
from policies.oracle import OraclePolicy

STUDY_SEEDS = (201, 202, 203)
QUOTA = {"successes_per_object": "3", "max_attempts_per_object": "12", "max_attempts": "150"}


class StudyPolicy(OraclePolicy):
    name = "oracle-study"
    log: Path | None = None
    top, sampled, deep = 4, 4, 120
    context: ClassVar[dict[str, str]] = {}

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        found, order = self.candidates(observation, jaws, ground_truth)
        assert ground_truth is not None and ground_truth.rehearse is not None
        executable: list[int] = []
        for index in self.executable(found, order, ground_truth):
            executable.append(index)
            if len(executable) >= self.top + self.deep:
                break
        if not executable:
            return []
        pick_rng = np.random.default_rng(len(found) * 7919 + len(executable))
        rest = list(range(self.top, len(executable)))
        chosen = list(range(min(self.top, len(executable)))) + sorted(
            pick_rng.choice(rest, min(self.sampled, len(rest)), replace=False).tolist()) if rest else \
            list(range(len(executable)))
        lines = []
        for rank in chosen:
            index = executable[rank]
            result = ground_truth.rehearse(found.grasp(index))
            line = {**self.context, "rank": rank, "object": ground_truth.names[int(found.obj[index])],
                    "cost": float(found.cost[index]), "outcome": result.outcome, "success": result.success,
                    **{name: float(values[index]) for name, values in found.terms.items()}}
            lines.append(json.dumps(line))
        if self.log is not None:
            with self.log.open("a") as handle:
                handle.write("\n".join(lines) + "\n")
        return [found.grasp(executable[0], 1.0)]


def specs(groups: tuple[str, ...]) -> list[SetSpec]:
    """Table V's clutter protocols at seeds no table uses: the parallel jaw at every study seed, three
    fingers at the first two."""
    return [SetSpec(load(protocol, QUOTA), StudyPolicy.name, gripper, group, seed, run_id="oracle-study")
            for group in groups for gripper, seeds in (("parallel", STUDY_SEEDS), ("three-finger", STUDY_SEEDS[:2]))
            for protocol in ("clutter10", "clutter5") for seed in seeds]


def run(out: Path, shard: int, shards: int, groups: tuple[str, ...], grippers: tuple[str, ...]) -> None:
    registry.BUILTIN[StudyPolicy.name] = StudyPolicy
    out.mkdir(parents=True, exist_ok=True)
    StudyPolicy.log = out / f"candidates-{shard}.jsonl"
    for number, spec in enumerate(s for s in specs(groups) if s.gripper in grippers):
        if number % shards != shard:
            continue
        StudyPolicy.context = {"protocol": spec.protocol.name, "gripper": spec.gripper, "group": spec.group,
                               "seed": str(spec.seed)}
        folder = out / spec.set_id
        folder.joinpath("sets").mkdir(parents=True, exist_ok=True)
        run_set(spec, folder)
        print(f"done {spec.set_id}", flush=True)


FEATURES = ("offset_m", "width_m", "margin_m", "margin_d1_m", "margin_d2_m", "level", "wider", "chord_m",
            "below_top_m", "top_m", "support_m", "area_m2", "point_below_top_m", "closing_along_major", "elongation")


def read_lines(out: Path) -> list[dict]:
    """Every logged candidate, with ``step`` numbering the plan call it came from (its rank 0 starts one)."""
    lines, step = [], -1
    for path in sorted(out.glob("candidates-*.jsonl")):
        for text in path.open():
            if text.strip():
                line = json.loads(text)
                step += line["rank"] == 0
                lines.append({**line, "step": step})
    return lines


def offline_choice(lines: list[dict], score: np.ndarray) -> float:
    """Success rate if each step executed its rehearsed candidate of the highest ``score``."""
    best: dict[int, tuple[float, bool]] = {}
    for line, value in zip(lines, score, strict=True):
        if line["step"] not in best or value > best[line["step"]][0]:
            best[line["step"]] = (float(value), bool(line["success"]))
    return float(np.mean([ok for _, ok in best.values()]))


def logistic(x: np.ndarray, y: np.ndarray, ridge: float = 1.0, iterations: int = 50) -> np.ndarray:
    """Weights (intercept first) of a ridge-penalised logistic regression, by Newton's method."""
    design = np.hstack([np.ones((len(x), 1)), x])
    weights = np.zeros(design.shape[1])
    penalty = np.full(design.shape[1], ridge)
    penalty[0] = 0.0
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-design @ weights))
        gradient = design.T @ (y - p) - penalty * weights
        hessian = (design * (p * (1 - p))[:, None]).T @ design + np.diag(penalty)
        weights += np.linalg.solve(hessian, gradient)
    return weights


def fit(out: Path, gripper: str | None) -> None:
    lines = [line for line in read_lines(out) if gripper is None or line["gripper"] == gripper]
    y = np.array([line["success"] for line in lines], float)
    x = np.array([[line[name] for name in FEATURES] for line in lines], float)
    x = np.nan_to_num(x, nan=0.0)
    mean, scale = x.mean(0), x.std(0) + 1e-12
    weights = logistic((x - mean) / scale, y)
    print(f"{len(lines)} rehearsed candidates, {int(y.sum())} succeeded ({y.mean():.1%}); "
          f"first ranked: {np.mean([line['success'] for line in lines if line['rank'] == 0]):.1%}")
    from collections import Counter
    print("failures:", Counter(line["outcome"] for line in lines if not line["success"]).most_common())
    steps = sorted({line["step"] for line in lines})
    any_ok = np.mean([any(line["success"] for line in lines if line["step"] == step) for step in steps])
    rank = np.array([-line["rank"] for line in lines], float)
    print(f"steps {len(steps)}: the oracle's choice {offline_choice(lines, rank):.1%}, "
          f"some rehearsed candidate {any_ok:.1%}")
    seeds = sorted({line["seed"] for line in lines})
    held_out = np.zeros(len(lines))
    for seed in seeds:  # each seed scored by weights fitted on the others
        train = np.array([line["seed"] != seed for line in lines])
        w = logistic((x[train] - mean) / scale, y[train])
        held_out[~train] = ((x[~train] - mean) / scale) @ w[1:]
    print(f"the fitted score, each seed held out: {offline_choice(lines, held_out):.1%}")
    print(f"{'feature':<22}{'weight/sd':>10}{'weight/unit':>14}{'mean ok':>10}{'mean fail':>10}")
    for name, w, sd, column in zip(FEATURES, weights[1:], scale, x.T, strict=True):
        print(f"{name:<22}{w:>10.3f}{w / sd:>14.3f}{column[y == 1].mean():>10.4f}{column[y == 0].mean():>10.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--shard", default="0/1")
    parser.add_argument("--fit", action="store_true", help="fit the weights to what the study logged")
    parser.add_argument("--gripper", default=None, help="fit one gripper's candidates only")
    parser.add_argument("--groups", nargs="+", default=["train"])
    parser.add_argument("--grippers", nargs="+", default=["parallel", "three-finger"])
    args = parser.parse_args()
    if args.fit:
        fit(args.out, args.gripper)
        return
    shard, shards = (int(x) for x in args.shard.split("/"))
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    run(args.out, shard, shards, tuple(args.groups), tuple(args.grippers))


if __name__ == "__main__":
    main()
