"""Rules 8 and 9 of RULES.md: the oracle's Table V headline per hand and seed, with the table noise of
05cbacd and NumPy's ziggurat noise, pooled over seeds 0-4, and the parallel jaw's failures compared.

Run from the repository root: python results/reference/bench/step-overhead/noise-five-draws/pool.py
"""

from pathlib import Path

import pandas as pd
from scipy.stats import binomtest

BENCH = Path("results/reference/bench/step-overhead")
HERE = BENCH / "noise-five-draws"
RUNS = {("table", 0): BENCH / "try1-05cbacd/table5-oracle",
        ("ziggurat", 0): Path("results/reference/92ebfb8/table5-oracle"),
        **{("table", seed): BENCH / f"noise-three-draws/oracle-05cbacd-seed{seed}" for seed in (1, 2)},
        **{("ziggurat", seed): BENCH / f"noise-three-draws/oracle-655c079-seed{seed}" for seed in (1, 2)},
        **{("table", seed): HERE / f"oracle-05cbacd-seed{seed}" for seed in (3, 4)},
        **{("ziggurat", seed): HERE / f"oracle-3bc285f-seed{seed}" for seed in (3, 4)}}
NOISE = {"table": "quantile table (05cbacd)", "ziggurat": "ziggurat (655c079 / 3bc285f)"}

rows = []
for (noise, seed), folder in RUNS.items():
    summary = pd.read_csv(folder / "summary.csv")
    for gripper, cells in summary.groupby("gripper"):
        rows.append({"noise": NOISE[noise], "seed": seed, "gripper": gripper,
                     "steps": int(cells.steps.sum()), "successes": int(cells.successes.sum())})
by_seed = pd.DataFrame(rows).sort_values(["gripper", "noise", "seed"])
by_seed["failures"] = by_seed.steps - by_seed.successes
by_seed["headline %"] = (100 * by_seed.successes / by_seed.steps).round(2)
pooled = by_seed.groupby(["gripper", "noise"])[["steps", "successes", "failures"]].sum()
pooled["pooled %"] = (100 * pooled.successes / pooled.steps).round(2)
print(by_seed.to_string(index=False))
print(pooled.to_string())
for gripper in ("parallel", "three-finger"):
    table, ziggurat = (int(pooled.loc[(gripper, NOISE[n]), "failures"]) for n in ("table", "ziggurat"))
    gap = pooled.loc[(gripper, NOISE["table"]), "pooled %"] - pooled.loc[(gripper, NOISE["ziggurat"]), "pooled %"]
    test = binomtest(table, table + ziggurat, 0.5)
    print(f"{gripper}: {gap:+.2f} points (rule 8: within 1); failures {table} against {ziggurat}, "
          f"two-sided binomial p = {test.pvalue:.3f} (rule 9: p < 0.05 fails)")
by_seed.to_csv(HERE / "by_seed.csv", index=False)
pooled.to_csv(HERE / "pooled.csv")
