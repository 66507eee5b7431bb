"""The papers' grids, run and laid out as the papers print them, with their numbers beside ours."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from harness.contract import HarnessError
from harness.trials import protocols as protocol_files
from harness.trials import results
from harness.trials.campaign import run_campaign
from harness.trials.runner import SetSpec

TABLES = {
    "table5": {"protocols": ("single", "clutter5", "clutter10"), "grippers": ("parallel", "three-finger"),
               "groups": ("known", "unknown"), "title": "Paper A, Table V: success rate (%) by gripper, objects and M"},
    "table4b": {"protocols": ("household150",), "grippers": ("three-finger",), "groups": ("common", "adversarial"),
                "title": "Paper B, Table 4: success rate (%) on household objects"},
}


def table_specs(table: str, policy: str, seed: int, overrides: dict[str, str]) -> list[SetSpec]:
    if table not in TABLES:
        raise HarnessError(f"unknown table {table!r}; available: {', '.join(TABLES)}")
    layout = TABLES[table]
    specs = []
    for name in layout["protocols"]:
        protocol = protocol_files.load(name, overrides)
        for gripper in layout["grippers"]:
            for group in layout["groups"]:
                specs.append(SetSpec(protocol, policy, gripper, group, seed, run_id=f"{table}-{policy}-s{seed}"))
    return specs


def paper_layout(table: str, summary: pd.DataFrame) -> pd.DataFrame:
    """Rows gripper x group, one column per protocol: 'headline [95 % CI] n=steps; executed rate n=executed;
    objects short of quota (paper)'. The headline counts every step; the papers' rates sit beside it."""
    layout = TABLES[table]
    rows = []
    for gripper in layout["grippers"]:
        for group in layout["groups"]:
            row = {"gripper": gripper, "objects": group}
            for name in layout["protocols"]:
                protocol = protocol_files.load(name)
                cell = summary[(summary.protocol == name) & (summary.gripper == gripper) & (summary.group == group)]
                paper = protocol.paper_reference.get(f"{gripper}/{group}")
                label = name if len(layout["protocols"]) == 1 else f"M={protocol.objects_per_scene}"
                if cell.empty:
                    row[label] = "not run"
                    continue
                c = cell.iloc[0]
                ours = (f"{100 * c.success_rate:.2f} [{100 * c.ci95_low:.1f}-{100 * c.ci95_high:.1f}] n={c.steps}; "
                        f"executed {100 * c.executed_success_rate:.2f} n={c.executed}")
                short = getattr(c, "short_of_quota", "")
                named = isinstance(short, str) and short
                ours += f"; short of quota: {short}" if named else results.short_of_quota_note(c, "; ")
                row[label] = ours + (f" (paper {paper:.2f})" if paper is not None else "")
            rows.append(row)
    return pd.DataFrame(rows)


def reproduce(table: str, policy: str, seed: int, out: Path, workers: int, backend: str, resume: bool,
              overrides: dict[str, str]) -> tuple[pd.DataFrame, Path]:
    specs = table_specs(table, policy, seed, overrides)
    result = run_campaign(specs, out, workers=workers, backend=backend, resume=resume)
    layout = paper_layout(table, result.summary)
    layout.to_csv(out / f"{table}.csv", index=False)
    privileged = bool(result.summary["privileged"].any()) if "privileged" in result.summary else False
    (out / f"{table}.md").write_text(
        f"# {TABLES[table]['title']}\n\npolicy: {policy}{' (PRIVILEGED: sees ground truth)' if privileged else ''}, "
        f"seed {seed}, overrides: {overrides or 'none'}\n\nEach cell: success rate over every step the robot was "
        "asked to grasp [95 % Wilson interval] n=steps; the rate per executed grasp; objects short of quota; "
        "the paper's figure.\n\n" + layout.to_markdown(index=False) + "\n")
    return layout, out / f"{table}.md"
