"""Are the oracle's misses luck or a property of the grasp? Rehearse its choice and small perturbations.

At every step the oracle (shipped score, its defaults) picks its grasp as it always does; the study
rehearses that grasp and ``perturbations`` (8) copies of it moved by up to 1 px in u and v, 1 px in
width and 2 degrees in angle (about a millimetre and a few millimetres at the jaws), then executes
the choice, so the scene evolves as under the oracle. One JSON line per step: the object, the
choice's outcome and the perturbed outcomes. If the misses were chaotic, a perturbed copy of a
missed grasp would succeed about as often as one of a grasp that succeeded; if they are a property
of the grasp and the pose, it fails as well, and a better oracle must see what physics sees.

    python bench/oracle_sensitivity.py --out /tmp/sensitivity --shard 0/2 &
    python bench/oracle_sensitivity.py --out /tmp/sensitivity --shard 1/2
    python bench/oracle_sensitivity.py --out /tmp/sensitivity --summary results/reference/oracle_sensitivity/summary.csv
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd

from harness.contract import GroundTruth, ImageGrasp, JawGeometry, Observation
from harness.files import atomic_write
from harness.trials.protocols import load
from harness.trials.results import git_commit
from harness.trials.runner import SetSpec, run_set
from policies import registry
from policies.oracle import OraclePolicy

SEED = 0
QUOTA = {"successes_per_object": "4", "max_attempts_per_object": "16", "max_attempts": "200"}


class SensitivityPolicy(OraclePolicy):
    """The oracle's own choice, rehearsed with its perturbed copies before it is executed."""

    name = "oracle-sensitivity"
    perturbations = 8
    log: Path | None = None
    context: ClassVar[dict[str, str]] = {}

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        found, order = self.candidates(observation, jaws, ground_truth)
        assert ground_truth is not None and ground_truth.rehearse is not None
        best = next(self.executable(found, order, ground_truth), None)
        if best is None:
            return []
        chosen = found.grasp(best, 1.0)
        shifts = np.random.default_rng(len(found)).uniform(-1.0, 1.0, (self.perturbations, 4))
        perturbed = [ImageGrasp(chosen.u + du, chosen.v + dv, chosen.theta + math.radians(2 * dt),
                                chosen.width_px + dw, confidence=1.0) for du, dv, dt, dw in shifts]
        line = {"object": ground_truth.names[int(found.obj[best])],
                "outcome": ground_truth.rehearse(chosen).outcome,
                "perturbed": [ground_truth.rehearse(grasp).outcome for grasp in perturbed]}
        if self.log is not None:
            with self.log.open("a") as handle:
                handle.write(json.dumps({**self.context, **line}) + "\n")
        return [chosen]


def specs() -> list[SetSpec]:
    return [SetSpec(load("clutter10", QUOTA), SensitivityPolicy.name, gripper, group, SEED, run_id="sensitivity")
            for gripper in ("parallel", "three-finger") for group in ("known", "unknown")]


def run(out: Path, shard: int, shards: int) -> None:
    registry.BUILTIN[SensitivityPolicy.name] = SensitivityPolicy
    out.mkdir(parents=True, exist_ok=True)
    record = {"git_commit": git_commit(), "command": "python bench/oracle_sensitivity.py " + " ".join(sys.argv[1:])}
    atomic_write(out / f"manifest-{shard}.json", json.dumps(record, indent=1).encode())
    SensitivityPolicy.log = out / f"steps-{shard}.jsonl"
    for number, spec in enumerate(specs()):
        if number % shards == shard:
            SensitivityPolicy.context = {"gripper": spec.gripper, "group": spec.group}
            folder = out / spec.set_id
            folder.joinpath("sets").mkdir(parents=True, exist_ok=True)
            run_set(spec, folder)
            print(f"done {spec.set_id}", flush=True)


def summary(out: Path) -> pd.DataFrame:
    """Per gripper: how often a perturbed copy succeeds, after the choice succeeded and after it missed."""
    lines = [json.loads(text) for path in sorted(out.glob("steps-*.jsonl")) for text in path.open() if text.strip()]
    if not lines:
        raise SystemExit(f"no study lines under {out}: run the study first")
    rows = []
    for gripper in sorted({line["gripper"] for line in lines}):
        mine = [line for line in lines if line["gripper"] == gripper]
        for chosen in ("success", "miss"):
            steps = [line for line in mine if (line["outcome"] == "success") == (chosen == "success")]
            copies = [outcome for line in steps for outcome in line["perturbed"] if outcome != "refused"]
            misses = Counter(line["object"] for line in steps) if chosen == "miss" else Counter()
            rows.append({"gripper": gripper, "choice": chosen, "steps": len(steps),
                         "perturbed_rehearsed": len(copies),
                         "perturbed_success_rate": round(float(np.mean([o == "success" for o in copies])), 4)
                         if copies else float("nan"),
                         "objects": " ".join(f"{name} {n}" for name, n in misses.most_common())})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--shard", default="0/1", help="i/n: run every n-th set from the i-th")
    parser.add_argument("--summary", type=Path, help="write the summary table here instead of running")
    args = parser.parse_args()
    if args.summary is not None:
        table = summary(args.out)
        print(table.to_string(index=False))
        atomic_write(args.summary, table.to_csv(index=False).encode())
        return
    shard, shards = (int(x) for x in args.shard.split("/"))
    run(args.out, shard, shards)


if __name__ == "__main__":
    main()
