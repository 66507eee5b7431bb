"""The papers' grids, run and laid out as the papers print them, with their numbers beside ours."""

from __future__ import annotations

from collections.abc import Sequence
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


def table_specs(table: str, policies: Sequence[str], seed: int, overrides: dict[str, str],
                grippers: Sequence[str] | None = None,
                policy_options: tuple[tuple[str, str], ...] = ()) -> list[SetSpec]:
    """The table's sets; ``grippers``: only these of the table's grippers (a network that plans for one
    hand, e.g. paper B's triangles on the three-fingered hand); ``policy_options``: constructor options
    every policy of the table is made with (a read-out setting compared on the same seeds)."""
    if table not in TABLES:
        raise HarnessError(f"unknown table {table!r}; available: {', '.join(TABLES)}")
    layout = TABLES[table]
    chosen = tuple(grippers or layout["grippers"])
    if not set(chosen) <= set(layout["grippers"]):
        raise HarnessError(f"{table} has the grippers {', '.join(layout['grippers'])}, not {', '.join(chosen)}")
    run_id = f"{table}-{'+'.join(policies)}-s{seed}"
    return [SetSpec(protocol_files.load(name, overrides), policy, gripper, group, seed, run_id=run_id,
                    policy_options=policy_options)
            for policy in policies for name in layout["protocols"] for gripper in layout["grippers"]
            if gripper in chosen for group in layout["groups"]]


def paper_layout(table: str, summary: pd.DataFrame) -> pd.DataFrame:
    """Rows gripper x group x policy, one column per protocol, then the paper's row for that gripper and
    group. Our cells: 'headline [95 % CI] n=steps; executed rate n=executed; objects short of quota'. The
    headline counts every step; the papers' rates (per executed grasp, on a real robot) sit below."""
    layout = TABLES[table]
    policies = list(dict.fromkeys(summary["policy"])) if "policy" in summary else [""]
    loaded = {name: protocol_files.load(name) for name in layout["protocols"]}
    labels = {name: name if len(loaded) == 1 else f"M={p.objects_per_scene}" for name, p in loaded.items()}
    rows = []
    run = set(summary["gripper"]) if "gripper" in summary else set(layout["grippers"])
    for gripper in [g for g in layout["grippers"] if g in run]:
        for group in layout["groups"]:
            for policy in policies:
                privileged = _privileged(summary, policy)
                row = {"gripper": gripper, "objects": group, "policy": policy + (" (privileged)" if privileged else "")}
                for name in layout["protocols"]:
                    cell = summary[(summary.protocol == name) & (summary.gripper == gripper) & (summary.group == group)
                                   & ((summary.policy == policy) if "policy" in summary else True)]
                    row[labels[name]] = "not run" if cell.empty else _cell(cell.iloc[0])
                rows.append(row)
            paper = {"gripper": gripper, "objects": group, "policy": "paper (real robot)"}
            for name, protocol in loaded.items():
                figure = protocol.paper_reference.get(f"{gripper}/{group}")
                paper[labels[name]] = f"{figure:.2f}" if figure is not None else "-"
            rows.append(paper)
    return pd.DataFrame(rows)


def _privileged(summary: pd.DataFrame, policy: str) -> bool:
    if "privileged" not in summary or "policy" not in summary:
        return False
    return bool(summary.loc[summary.policy == policy, "privileged"].astype(str).str.lower().eq("true").any())


def _cell(c) -> str:
    ours = (f"{100 * c.success_rate:.2f} [{100 * c.ci95_low:.1f}-{100 * c.ci95_high:.1f}] n={c.steps}; "
            f"executed {100 * c.executed_success_rate:.2f} n={c.executed}")
    short = getattr(c, "short_of_quota", "")
    return ours + (f"; short of quota: {short}" if isinstance(short, str) and short
                   else results.short_of_quota_note(c, "; "))


def reproduce(table: str, policies: Sequence[str], seed: int, out: Path, workers: int, backend: str, resume: bool,
              overrides: dict[str, str], grippers: Sequence[str] | None = None,
              policy_options: tuple[tuple[str, str], ...] = ()) -> tuple[pd.DataFrame, Path]:
    specs = table_specs(table, policies, seed, overrides, grippers, policy_options)
    result = run_campaign(specs, out, workers=workers, backend=backend, resume=resume)
    layout = paper_layout(table, result.summary)
    layout.to_csv(out / f"{table}.csv", index=False)
    (out / f"{table}.md").write_text(
        f"# {TABLES[table]['title']}\n\npolicies: {', '.join(policies)}; seed {seed}, "
        f"overrides: {overrides or 'none'}; policy options: {dict(policy_options) or 'none'}. "
        "A privileged policy sees the scene's ground truth (and the ceiling rehearses its grasps in physics): "
        "it shows what the harness lets anyone reach.\n\nEach cell: success rate over every step the robot was "
        "asked to grasp [95 % Wilson interval] n=steps; the rate per executed grasp; objects short of quota. "
        "The paper's row is its real robot's rate per executed grasp.\n\n" + layout.to_markdown(index=False) + "\n")
    return layout, out / f"{table}.md"
