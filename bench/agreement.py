"""A fixed set of attempts (the oracle's by default), one outcome each: run it on two checkouts and compare.

Every object of the ``known`` and ``unknown`` sets alone at seeded poses, and the first grasp in
seeded 10-object piles, with both grippers. Each attempt starts from a scene that does not depend
on how the hand moves (a fresh drop), and the oracle plans from what it sees there, so two versions
of the harness execute the same grasp; only the motion and the physics can make them differ.
``harness bench --parts fidelity --baseline REV`` runs it on this checkout and on REV and writes
the confusion between their outcomes and the agreement per object.

    python bench/agreement.py --out rows.csv [--tree CHECKOUT] [--seeds 3] [--piles 20]
"""

from __future__ import annotations

from own_checkout import use_tree

import argparse
import csv
import sys
from pathlib import Path

from attempt_cost import pin_to_one_core


def single_attempts(seeds: int, grippers: list[str], policy: str = "oracle") -> list[dict]:
    from harness.sim import assets
    from harness.trials.trial import grasp_once
    from policies.registry import make_policy

    rows = []
    for set_name in ("known", "unknown"):
        for spec in assets.load_object_set(set_name).objects:
            for gripper in grippers:
                for seed in range(1000, 1000 + seeds):
                    result, _, _ = grasp_once(set_name, spec.name, make_policy(policy), gripper, seed=seed)
                    rows.append({"case": "single", "set": set_name, "object": spec.name, "gripper": gripper,
                                 "seed": seed, "outcome": result.outcome})
    return rows


def pile_attempts(piles: int, grippers: list[str], policy: str = "oracle") -> list[dict]:
    import numpy as np

    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world
    from harness.trials.trial import run_trial
    from policies.registry import make_policy

    rows = []
    for gripper in grippers:
        for seed in range(piles):
            rng = np.random.default_rng(seed)
            with build_world(sample_specs("known", 10, rng), gripper, rng=rng) as world:
                assert world.executor is not None
                result = run_trial(world.executor, world.camera, make_policy(policy))
            target = result.attempt.target if result.attempt is not None else ""
            rows.append({"case": "pile10", "set": "known", "object": target or "", "gripper": gripper,
                         "seed": seed, "outcome": result.outcome})
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--tree", type=Path, help="import the harness from this checkout, not the installed one")
    parser.add_argument("--seeds", type=int, default=3, help="poses per object alone")
    parser.add_argument("--piles", type=int, default=20, help="seeded 10-object piles per gripper")
    parser.add_argument("--grippers", nargs="+", default=["parallel", "three-finger"])
    parser.add_argument("--policy", default="oracle", help="any registered policy that needs no options")
    args = parser.parse_args(argv)
    if args.tree:
        use_tree(args.tree)
    pin_to_one_core()
    rows = (single_attempts(args.seeds, args.grippers, args.policy)
            + pile_attempts(args.piles, args.grippers, args.policy))
    with args.out.open("w", newline="") as stream:
        writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"{len(rows)} attempts written to {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
