"""Table V cells pooled over several runs (seeds), beside paper A's figures: one seed's cell moves by a few
points with the seed, so a claim about a cell is made on the sum of several.

Each run is a folder with a ``summary.csv`` (``reproduce table5`` or ``run``). A cell's pooled rate is the
sum of its successes over the sum of its steps (the headline: every step counts); "within 5 points"
compares it with the paper's real-robot rate for that gripper and group.

    python bench/table5_pooled.py RUN [RUN ...] [--policy affga] [--gripper parallel] [--out pooled.md]
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
from pathlib import Path

import pandas as pd

from harness.trials import protocols

PROTOCOLS = ("single", "clutter5", "clutter10")
FAILURES = ("blocked", "pushed", "dropped", "empty", "unheld", "wrong_object", "multiple", "no_grasp",
            "policy_error")


def pooled(runs: list[Path], policy: str, grippers: tuple[str, ...]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per cell: each run's rate, the pooled rate, the paper's, and whether the pooled one is within 5 points;
    and per gripper the pooled failures by type."""
    frames = []
    for index, run in enumerate(runs):
        summary = pd.read_csv(run / "summary.csv")
        summary = summary[(summary.policy == policy) & summary.gripper.isin(grippers)
                          & summary.protocol.isin(PROTOCOLS)].assign(run=index)
        frames.append(summary)
    rows = pd.concat(frames, ignore_index=True)
    if rows.empty:
        raise SystemExit(f"no Table V cells of {policy} with {', '.join(grippers)} in {', '.join(map(str, runs))}")
    cells = []
    for (gripper, group, protocol), cell in rows.groupby(["gripper", "group", "protocol"], sort=False):
        paper = protocols.load(protocol).paper_reference.get(f"{gripper}/{group}")
        steps, successes = int(cell.steps.sum()), int(cell.successes.sum())
        entry = {"gripper": gripper, "objects": group, "protocol": protocol, "paper": paper}
        for run_index in range(len(runs)):
            one = cell[cell.run == run_index]
            rate = f"{100 * one.successes.sum() / one.steps.sum():.1f} % of {int(one.steps.sum())}" if len(one) else "-"
            entry[f"run {run_index}"] = rate
        entry["pooled"] = f"{100 * successes / steps:.1f} % of {steps}"
        entry["short of the paper (points)"] = round(paper - 100 * successes / steps, 2) if paper else None
        entry["within 5 points"] = paper is None or 100 * successes / steps >= paper - 5
        entry["no_grasp"] = int(cell.failures_no_grasp.sum())
        cells.append(entry)
    failures = rows.groupby("gripper")[[f"failures_{name}" for name in FAILURES] + ["steps", "successes"]].sum()
    failures.columns = [c.removeprefix("failures_") for c in failures.columns]
    return pd.DataFrame(cells), failures.reset_index()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--policy", default="affga")
    parser.add_argument("--gripper", nargs="+", default=["parallel", "three-finger"])
    parser.add_argument("--out", type=Path, help="write the tables as markdown here too")
    args = parser.parse_args()
    cells, failures = pooled(args.runs, args.policy, tuple(args.gripper))
    runs = "\n".join(f"- run {i}: `{run}`" for i, run in enumerate(args.runs))
    text = (f"# {args.policy}, Table V cells pooled over {len(args.runs)} runs\n\n{runs}\n\n"
            f"{cells.to_markdown(index=False)}\n\nPooled by gripper (steps, successes and failures by type):\n\n"
            f"{failures.to_markdown(index=False)}\n")
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
