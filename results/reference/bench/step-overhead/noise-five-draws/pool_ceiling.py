"""Rule 10 of RULES.md: the ceiling's Table V headline and rehearsals per hand and seed, with the table noise
of 05cbacd and NumPy's ziggurat, pooled over seeds 0-2. Reads the runs' rows (``sets/*.csv``, not
committed: the folders are given on the command line) and writes the small tables beside this script.

    python results/reference/bench/step-overhead/noise-five-draws/pool_ceiling.py \\
        table:0=RUN table:1=RUN table:2=RUN ziggurat:0=RUN ziggurat:1=RUN ziggurat:2=RUN
"""

import sys
from pathlib import Path

import pandas as pd

HERE = Path("results/reference/bench/step-overhead/noise-five-draws")
rows = []
for argument in sys.argv[1:]:
    label, folder = argument.split("=", 1)
    noise, seed = label.split(":")
    steps = pd.concat([pd.read_csv(path, keep_default_na=False) for path in sorted(Path(folder, "sets").glob("*.csv"))])
    steps = steps[steps.counted.astype(str) == "True"]
    for gripper, cells in steps.groupby("gripper"):
        rows.append({"noise": noise, "seed": int(seed), "gripper": gripper, "steps": len(cells),
                     "successes": int((cells.outcome == "success").sum()), "rehearsals": int(cells.rehearsals.sum()),
                     "most rehearsals in a step": int(cells.rehearsals.max())})
by_seed = pd.DataFrame(rows).sort_values(["gripper", "noise", "seed"])
by_seed["headline %"] = (100 * by_seed.successes / by_seed.steps).round(2)
pooled = by_seed.groupby(["gripper", "noise"])[["steps", "successes", "rehearsals"]].sum()
pooled["pooled %"] = (100 * pooled.successes / pooled.steps).round(2)
pooled["rehearsals per step"] = (pooled.rehearsals / pooled.steps).round(3)
print(by_seed.to_string(index=False))
print(pooled.to_string())
by_seed.to_csv(HERE / "ceiling_by_seed.csv", index=False)
pooled.to_csv(HERE / "ceiling_pooled.csv")
