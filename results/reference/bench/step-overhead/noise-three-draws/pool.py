"""Rule 7 of ../RULES.md: the oracle's Table V headline per hand and seed, with the table noise of 05cbacd
and NumPy's ziggurat noise, and both pooled over the seeds.

Run from the repository root: python results/reference/bench/step-overhead/noise-three-draws/pool.py
"""

from pathlib import Path

import pandas as pd

HERE = Path("results/reference/bench/step-overhead/noise-three-draws")
RUNS = {("05cbacd", 0): Path("results/reference/bench/step-overhead/try1-05cbacd/table5-oracle"),
        ("655c079", 0): Path("results/reference/92ebfb8/table5-oracle"),
        **{(commit, seed): HERE / f"oracle-{commit}-seed{seed}"
           for commit in ("05cbacd", "655c079") for seed in (1, 2)}}
NOISE = {"05cbacd": "quantile table (05cbacd)", "655c079": "ziggurat (655c079 = 92ebfb8)"}

rows = []
for (commit, seed), folder in RUNS.items():
    summary = pd.read_csv(folder / "summary.csv")
    for gripper, cells in summary.groupby("gripper"):
        rows.append({"noise": NOISE[commit], "seed": seed, "gripper": gripper,
                     "steps": int(cells.steps.sum()), "successes": int(cells.successes.sum())})
by_seed = pd.DataFrame(rows)
by_seed["headline %"] = (100 * by_seed.successes / by_seed.steps).round(2)
pooled = by_seed.groupby(["gripper", "noise"])[["steps", "successes"]].sum()
pooled["pooled %"] = (100 * pooled.successes / pooled.steps).round(2)
print(by_seed.to_string(index=False))
print(pooled.to_string())
by_seed.to_csv(HERE / "by_seed.csv", index=False)
pooled.to_csv(HERE / "pooled.csv")
