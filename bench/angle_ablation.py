"""Whether a network's angles matter: one set run twice, once as the policy reads it and once with every
pixel's angle bin drawn uniformly at random instead of the angle head's best, everything else the same
(the pixels, their order, the widths, the harness's checks).

A policy whose random-angle arm does as well as its own picks its pixels and widths, and the harness's
conversion (paper A's eq. 11 and the jaw footprints) discards the angles that put a jaw on something:
its angle head adds nothing. For AFFGA-Net and the triangle network (angle bins); GG-CNN regresses its
angle and is not covered.

    python bench/angle_ablation.py [--policy affga] [--gripper parallel] [--protocol single] \\
        [--objects train] [--weights W] [--seed 0] [--out folder]
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd


def _run(arguments: list[str], random_angles: bool, out: Path) -> pd.DataFrame:
    import policies.postprocess as postprocess
    from harness.cli import main

    own = postprocess.angle_mode_bins
    rng = np.random.default_rng(12345)

    def random_bins(values: np.ndarray, count: int, separation: int) -> np.ndarray:
        return rng.integers(0, values.shape[0], size=(count, values.shape[1]))

    if random_angles:
        postprocess.angle_mode_bins = random_bins  # for this arm only; the read-out looks it up per call
    try:
        argv, sys.argv = sys.argv, ["harness", "run", *arguments, "--workers", "1", "--out", str(out)]
        main()
    finally:
        sys.argv, postprocess.angle_mode_bins = argv, own
    return pd.read_csv(out / "trials.csv", keep_default_na=False)


def ablation(policy: str, gripper: str, protocol: str, objects: str, weights: str | None, seed: int,
             out: Path) -> pd.DataFrame:
    if policy not in ("affga", "triangle"):
        raise SystemExit(f"{policy} has no angle bins to draw at random: use affga or triangle")
    arguments = ["--protocol", protocol, "--policy", policy, "--gripper", gripper, "--objects", objects,
                 "--seed", str(seed), *(["--weights", weights] if weights else [])]
    rows = []
    for arm, random_angles in (("own angles", False), ("random angles", True)):
        trials = _run(arguments, random_angles, out / arm.replace(" ", "-"))
        success = trials["outcome"] == "success"
        failures = trials.loc[~success, "outcome"].value_counts()
        rows.append({"arm": arm, "steps": len(trials), "successes": int(success.sum()),
                     "success_pct": round(100 * success.mean(), 2),
                     "no_grasp": int((trials["outcome"] == "no_grasp").sum()),
                     "failures": ", ".join(f"{name} {count}" for name, count in failures.items())})
    return pd.DataFrame(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="affga")
    parser.add_argument("--gripper", default="parallel")
    parser.add_argument("--protocol", default="single")
    parser.add_argument("--objects", default="train")
    parser.add_argument("--weights", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="keep both runs and the table here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch)
        table = ablation(args.policy, args.gripper, args.protocol, args.objects, args.weights, args.seed, out)
        print(f"{args.protocol} / {args.policy} / {args.gripper} / {args.objects}, seed {args.seed}")
        print(table.to_string(index=False))
        if args.out is not None:
            table.to_csv(args.out / "angle_ablation.csv", index=False)


if __name__ == "__main__":
    main()
