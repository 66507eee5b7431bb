"""How a learned policy's executed grasps lie on their objects, and how each kind went: Table V's sets for one
hand, with the policy's chosen grasps read against the ground truth's segmentation.

For every step the policy planned, the script keeps each candidate's object (under its grasp pixel), how
elongated that object is in the image (its pixels' long over short extent), how far the jaws close along
its long axis (0 across, 1 along), as the oracle's cost reads them, and how far the grasp point lies from
the object's centre of mass in plan view. The rows' chosen grasps are then looked up there. The policy runs
as shipped: the ground truth is read beside it, never passed to it, and the sets run in this process (one
worker), so that the wrapped policy needs no registration.

    python bench/choice_axes.py [--policy affga] [--gripper parallel] [--quota N] [--out FOLDER] [--write F.csv]

It also writes, for the steps where nothing was executed, how many came in a row (the protocol re-places
the objects after five failures in a row; a step with no usable grasp leaves the scene as it was).
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from harness.trials.conversion import _median_depth, _world_point
from policies.oracle import closing_along, long_axis

ELONGATION_BINS = [0.0, 1.3, 1.8, math.inf]
CLOSING_BINS = [-0.01, 0.3, 0.7, 1.01]
OFFSET_BINS_MM = [0.0, 5.0, 10.0, 15.0, 20.0, 30.0, math.inf]


def _key(u: float, v: float, theta: float) -> tuple[float, float, float]:
    return round(float(u), 1), round(float(v), 1), round(float(theta), 2)


def logged(policy_class: type, seen: dict) -> type:
    """``policy_class`` that also keeps, in ``seen``, each candidate's elongation, closing and distance from
    its object's centre of mass (where the conversion reads the grasp point: the depth's 5 x 5 median)."""

    class Logged(policy_class):  # type: ignore[misc,valid-type]
        needs_ground_truth = True

        def plan(self, observation, jaws, ground_truth=None):
            grasps = super().plan(observation, jaws, None)
            segmentation = ground_truth.segmentation
            axes = {k: long_axis(*np.nonzero(segmentation == k))
                    for k in np.unique(segmentation[segmentation >= 0]).tolist()
                    if np.count_nonzero(segmentation == k) > 2}
            height, width = segmentation.shape
            for grasp in grasps:
                iu, iv = round(grasp.u), round(grasp.v)
                k = int(segmentation[iv, iu]) if 0 <= iv < height and 0 <= iu < width else -1
                major, elongation = axes.get(k, (None, math.nan))
                closing = float(closing_along(grasp.theta, major)) if major is not None else math.nan
                offset = math.nan
                if k >= 0:
                    point = _world_point(observation, grasp.u, grasp.v,
                                         _median_depth(observation.depth, grasp.u, grasp.v))
                    offset = float(np.hypot(*(point[:2] - ground_truth.centres_of_mass[k][:2])))
                seen[_key(grasp.u, grasp.v, grasp.theta)] = (elongation, closing, offset)
            return grasps

    return Logged


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default="affga")
    parser.add_argument("--gripper", default="parallel")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quota", type=int, default=0, help="successes per object (default: the papers')")
    parser.add_argument("--out", type=Path, default=None, help="the run's folder (default: a temporary one)")
    parser.add_argument("--write", type=Path, default=None, help="the table by elongation and closing, as CSV")
    args = parser.parse_args()

    from harness.trials.campaign import run_campaign
    from harness.trials.reproduce import table_specs
    from policies import registry

    seen: dict = {}
    registry.BUILTIN[args.policy] = logged(registry.available()[args.policy], seen)
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch) / "run"
        overrides = {"successes_per_object": str(args.quota)} if args.quota else {}
        run_campaign(table_specs("table5", [args.policy], args.seed, overrides, [args.gripper]), out)
        trials = pd.read_csv(out / "trials.csv")
    trials = trials[trials.counted]
    executed = trials[trials.grasp_u.notna()]
    found = [seen.get(_key(u, v, t), (math.nan,) * 3)
             for u, v, t in zip(executed.grasp_u, executed.grasp_v, executed.grasp_theta, strict=True)]
    executed = executed.assign(elongation=[f[0] for f in found], closing=[f[1] for f in found],
                               offset_mm=[1e3 * f[2] for f in found], success=executed.outcome == "success")
    print(f"{len(executed)} executed steps, {executed.elongation.notna().mean():.1%} looked up")
    executed["elongation_bin"] = pd.cut(executed.elongation, ELONGATION_BINS,
                                        labels=["under 1.3", "1.3-1.8", "over 1.8"])
    executed["closing_bin"] = pd.cut(executed.closing, CLOSING_BINS, labels=["across", "between", "along"])
    table = executed.groupby(["elongation_bin", "closing_bin"], observed=True).agg(
        steps=("success", "size"), success_rate=("success", "mean"),
        dropped=("outcome", lambda o: int((o == "dropped").sum())))
    print(table.round(3).to_string())
    executed["offset_bin"] = pd.cut(executed.offset_mm, OFFSET_BINS_MM)
    by_offset = executed.groupby("offset_bin", observed=True).agg(
        steps=("success", "size"), success_rate=("success", "mean"),
        dropped=("outcome", lambda o: int((o == "dropped").sum())))
    print("by the grasp point's distance from its object's centre of mass in plan view (mm):")
    print(by_offset.round(3).to_string())
    runs = [len(run) for _, rows in trials.groupby("set_id", sort=False)
            for run in "".join("x" if n else "." for n in rows.grasp_u.isna()).split(".") if run]
    print(f"steps with nothing executed: {sum(runs)}, in runs of {runs}")
    if args.write:
        table.round(4).to_csv(args.write)
        by_offset.round(4).to_csv(args.write.with_name(args.write.stem + "_by_offset.csv"))


if __name__ == "__main__":
    main()
