"""What a network policy's ``plan`` costs: wall seconds per call on fixed observations, one core.

Seeded 10-object piles of the ``known`` objects and single objects, each seen once by the overhead
camera with its depth noise; every network policy plans for each hand it is reported with, with and
without its fallback read-out. The median of ``--repeats`` calls per observation, then the median over
observations. ``--tree`` times another checkout in the same run, in its own process (its harness makes
the observations: compare checkouts whose scenes and camera agree), and says whether both checkouts'
policies propose the same candidates, by a digest of each plan.

    python bench/plan_cost.py [--piles 4] [--repeats 3] [--tree OLD_CHECKOUT] [--out plan_cost.csv]
"""

from __future__ import annotations

from own_checkout import use_tree

import argparse
import csv
import statistics
import subprocess
import sys
import time
from pathlib import Path

from attempt_cost import pin_to_one_core

CASES = (("affga", "parallel"), ("affga", "three-finger"), ("triangle", "three-finger"), ("rectangle", "parallel"))
"""(policy, hand) as the tables report them."""


def observations(piles: int, gripper: str) -> list:
    """(observation, jaws) of ``piles`` seeded 10-object piles and as many single objects."""
    import numpy as np

    from harness.sim import assets
    from harness.sim.world import build_world

    objects = assets.load_object_set("known").objects
    seen = []
    for seed in range(piles):
        for count in (10, 1):
            rng = np.random.default_rng(seed)
            pick = [objects[i] for i in rng.choice(len(objects), count, replace=False)]
            with build_world(pick, gripper, rng=rng, depth_noise=True) as world:
                assert world.gripper is not None
                seen.append((f"{count}-s{seed}", world.camera.observe(rng=rng), world.gripper.jaws()))
    return seen


def timed(piles: int, repeats: int, out: Path) -> None:
    """This process's policies on the observations, one row per policy, hand, fallback and observation."""
    import torch

    from policies.registry import make_policy

    torch.set_num_threads(1)
    rows = []
    for gripper in sorted({hand for _, hand in CASES}):
        seen = observations(piles, gripper)
        for name in [policy for policy, hand in CASES if hand == gripper]:
            for fallback in (0, 1):
                policy = make_policy(name, fallback=fallback)
                policy.plan(seen[0][1], seen[0][2])  # the first call builds what later calls reuse
                for label, observation, jaws in seen:
                    times = []
                    for _ in range(repeats):
                        start = time.perf_counter()
                        grasps = policy.plan(observation, jaws)
                        times.append(time.perf_counter() - start)
                    rows.append({"policy": name, "gripper": gripper, "fallback": fallback, "observation": label,
                                 "seconds": statistics.median(times), "candidates": len(grasps),
                                 "digest": digest(grasps)})
    with out.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def digest(grasps: list) -> str:
    """Of every candidate's fields, exactly (a float's repr round-trips)."""
    import hashlib

    fields = [(g.u, g.v, g.theta, g.width_px, g.jaw_sizes_px, g.confidence) for g in grasps]
    return hashlib.sha256(repr(fields).encode()).hexdigest()[:16]


def _rows(path: Path) -> list[dict]:
    with path.open() as stream:
        return list(csv.DictReader(stream))


def summary(path: Path) -> dict[tuple[str, str, str], float]:
    rows = _rows(path)
    groups: dict[tuple[str, str, str], list[float]] = {}
    for row in rows:
        groups.setdefault((row["policy"], row["gripper"], row["fallback"]), []).append(float(row["seconds"]))
    return {key: statistics.median(values) for key, values in groups.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--piles", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--tree", type=Path, help="another checkout, timed on the same observations")
    parser.add_argument("--out", type=Path, default=Path("plan_cost.csv"))
    parser.add_argument("--only", action="store_true", help=argparse.SUPPRESS)  # one checkout, in a child process
    args = parser.parse_args()
    pin_to_one_core()
    if args.only:
        timed(args.piles, args.repeats, args.out)
        return
    runs = {"this": args.out}
    if args.tree:
        runs["tree"] = args.out.with_name(f"{args.out.stem}_tree{args.out.suffix}")
    for which, out in runs.items():  # each in its own process: a checkout's modules never mix with another's
        command = [sys.executable, __file__, "--only", "--piles", str(args.piles), "--repeats", str(args.repeats),
                   "--out", str(out)]
        env_tree = ["--tree-path", str(args.tree)] if which == "tree" else []
        subprocess.run(command + env_tree, check=True)
    figures = {which: summary(out) for which, out in runs.items()}
    for key, seconds in figures["this"].items():
        before = f", {figures['tree'][key]:.3f} s on {args.tree}" if "tree" in figures else ""
        print(f"{' / '.join(key[:2])}, fallback {key[2]}: median {seconds:.3f} s a plan{before}")
    if "tree" in runs:
        same = [a["digest"] == b["digest"] for a, b in zip(_rows(runs["this"]), _rows(runs["tree"]), strict=True)]
        print(f"the same candidates in {sum(same)} of {len(same)} plans")
    print(f"rows in {', '.join(str(out) for out in runs.values())}")


if __name__ == "__main__":
    if "--tree-path" in sys.argv:
        at = sys.argv.index("--tree-path")
        use_tree(Path(sys.argv[at + 1]))
        del sys.argv[at:at + 2]
    main()
