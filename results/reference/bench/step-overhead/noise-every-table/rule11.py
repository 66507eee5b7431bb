"""Rule 11 of ../noise-five-draws/RULES.md: every reference table with the table noise (branch `noise`)
against the same table on the shipped noise, per policy and gripper, and each learned policy's Table V
cells against paper A.

Run from the repository root: python results/reference/bench/step-overhead/noise-every-table/rule11.py
"""

from pathlib import Path

import pandas as pd

from harness.trials import protocols

HERE = Path("results/reference/bench/step-overhead/noise-every-table")
REF = Path("results/reference")
BEFORE = {"table5-ceiling": REF / "92ebfb8/table5-ceiling", "table5-oracle": REF / "92ebfb8/table5-oracle",
          "table5-affga": REF / "3bc285f/table5-affga", "table5-triangle": REF / "3bc285f/table5-triangle",
          "table5-rectangle": REF / "92ebfb8/table5-rectangle",
          "table5-baselines-three-finger": REF / "92ebfb8/table5-baselines-three-finger",
          "table5-baselines-parallel": REF / "92ebfb8/table5-baselines-parallel",
          "table4b-ceiling-oracle": REF / "92ebfb8/table4b-ceiling-oracle",
          "table4b-triangle": REF / "3bc285f/table4b-triangle", "table4b-baselines": REF / "92ebfb8/table4b-baselines",
          "clutter10-affga": REF / "3bc285f/clutter10-affga"}
PRIVILEGED = {"ceiling", "oracle"}
LEARNED = {"affga", "triangle", "rectangle"}

rows, cells = [], []
for name, before in BEFORE.items():
    if not (HERE / name / "summary.csv").is_file():
        continue
    new, old = (pd.read_csv(folder / "summary.csv") for folder in (HERE / name, before))
    for (policy, gripper), group in new.groupby(["policy", "gripper"]):
        was = old[(old.policy == policy) & (old.gripper == gripper)]
        rate, before_rate = (100 * g.successes.sum() / g.steps.sum() for g in (group, was))
        limit = 1.0 if policy in PRIVILEGED else 2.0
        rows.append({"run": name, "policy": policy, "gripper": gripper, "steps": int(group.steps.sum()),
                     "noise table %": round(rate, 2), "ziggurat %": round(before_rate, 2),
                     "difference": round(rate - before_rate, 2), "limit": limit,
                     "holds": abs(rate - before_rate) <= limit})
    if name.startswith("table5") and set(new.policy) & LEARNED:
        for cell in new.itertuples():
            paper = protocols.load(cell.protocol).paper_reference.get(f"{cell.gripper}/{cell.group}")
            was = old[(old.policy == cell.policy) & (old.gripper == cell.gripper) & (old.protocol == cell.protocol)
                      & (old.group == cell.group)].iloc[0]
            within_before = 100 * was.success_rate >= paper - 5
            within_now = 100 * cell.success_rate >= paper - 5
            cells.append({"policy": cell.policy, "gripper": cell.gripper, "group": cell.group,
                          "protocol": cell.protocol, "paper": paper, "ziggurat %": round(100 * was.success_rate, 1),
                          "noise table %": round(100 * cell.success_rate, 1),
                          "holds": within_now or not within_before})
by_policy, by_cell = pd.DataFrame(rows), pd.DataFrame(cells)
print(by_policy.to_string(index=False))
print(by_cell.to_string(index=False))
print(f"(a) and (c): {'hold' if by_policy.holds.all() else 'FAIL'}; (b): {'holds' if by_cell.holds.all() else 'FAILS'}")
by_policy.to_csv(HERE / "by_policy.csv", index=False)
by_cell.to_csv(HERE / "learned_cells.csv", index=False)
