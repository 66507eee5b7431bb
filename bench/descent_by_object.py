"""How far each executed grasp came down, by object, and how the shallow and the deep ones went: from the
rows of one or more runs (``DIR/sets/*.csv``), for one protocol, object group and hand.

A grasp's descent is how far below its grasp point the TCP was sent (``world_z - depth_m``); the
conversion sends it less than the full depth where something under a jaw, or the floor under the
hand's lowest part at that opening, stops it. An object whose shallow grasps fail where its deep ones
succeed is pinched by its top.

    python bench/descent_by_object.py RUN [RUN ...] [--protocol single] [--group unknown] \\
        [--gripper parallel] [--policy affga] [--shallow-mm 25] [--out table.csv]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def descents(runs: list[Path], protocol: str, group: str, gripper: str, policy: str,
             shallow_mm: float) -> pd.DataFrame:
    """One row per object: steps, successes, the descent's mean, and the shallow grasps' count and successes."""
    pattern = f"{protocol}-{policy}-{gripper}-{group}-*.csv"
    files = [path for run in runs for path in sorted((run / "sets").glob(pattern))]
    if not files:
        raise SystemExit(f"no sets matching {pattern} under {', '.join(map(str, runs))}")
    rows = pd.concat([pd.read_csv(path, keep_default_na=False) for path in files], ignore_index=True)
    rows = rows[~rows["outcome"].isin(["no_grasp", "policy_error", "invalid"])].copy()
    for column in ("world_z", "depth_m", "opening_m"):
        rows[column] = pd.to_numeric(rows[column])
    rows["descent_mm"] = 1000 * (rows["world_z"] - rows["depth_m"])
    rows["success"] = rows["outcome"] == "success"
    rows["shallow"] = rows["descent_mm"] < shallow_mm
    table = rows.groupby("target").agg(
        steps=("success", "size"), successes=("success", "sum"),
        opening_mm=("opening_m", lambda o: round(1000 * o.mean(), 1)),
        descent_mm=("descent_mm", lambda d: round(d.mean(), 1)),
        shallow=("shallow", "sum"),
        shallow_successes=("success", lambda s: int(s[rows.loc[s.index, "shallow"]].sum())))
    table["failures"] = table["steps"] - table["successes"]
    return table.sort_values("failures", ascending=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--protocol", default="single")
    parser.add_argument("--group", default="unknown")
    parser.add_argument("--gripper", default="parallel")
    parser.add_argument("--policy", default="affga")
    parser.add_argument("--shallow-mm", type=float, default=25.0,
                        help="a descent under this many millimetres below the grasp point is shallow")
    parser.add_argument("--out", type=Path, default=None, help="also write the table as CSV")
    args = parser.parse_args()
    table = descents(args.runs, args.protocol, args.group, args.gripper, args.policy, args.shallow_mm)
    print(table.to_string())
    if args.out is not None:
        table.to_csv(args.out)


if __name__ == "__main__":
    main()
