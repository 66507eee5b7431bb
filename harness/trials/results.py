"""Result tables: the per-attempt rows, the success-rate summary, the manifest and the chart.

Everything here is computed from the rows alone, so ``python -m harness report DIR``
rebuilds the same tables that a run printed.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from harness.contract import Provenance
from harness.trials.protocols import Protocol

FAILURE_TYPES = ("blocked", "pushed", "dropped", "empty", "unheld", "wrong_object", "multiple", "no_grasp",
                 "policy_error", "invalid")
CELL = ["protocol", "policy", "gripper", "objects_per_scene", "group"]
NOT_EXECUTED = ("no_grasp", "policy_error")
"""Steps in which no grasp was executed. They count in the headline ``success_rate`` (the robot was
asked to grasp and did not: abstaining is not rewarded) and toward consecutive failures; the
per-executed-grasp rate is the second, separately named ``executed_success_rate``."""


def wilson_interval(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion (the right one for rates near 0 or 1)."""
    if trials == 0:
        return (math.nan, math.nan)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def set_files(out: Path, set_ids: list[str]) -> list[Path]:
    return [out / "sets" / f"{set_id}.csv" for set_id in set_ids]


def assemble_trials(out: Path, set_ids: list[str]) -> pd.DataFrame:
    """All sets' rows in the run's canonical set order, written atomically to ``trials.csv``."""
    frames = [pd.read_csv(path, keep_default_na=False, dtype=str) for path in set_files(out, set_ids) if path.exists()]
    trials = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    tmp = out / ".trials.csv.tmp"
    trials.to_csv(tmp, index=False)
    os.replace(tmp, out / "trials.csv")
    return trials


def summarize(trials: pd.DataFrame, protocols: dict[str, Protocol]) -> pd.DataFrame:
    """Success rate per cell with counts, a 95 % Wilson interval, failure types and unmet quotas.

    The headline ``success_rate`` is successes over every counted step (all but ``invalid``),
    executed or not; ``executed_success_rate`` is over executed grasps only.
    """
    if trials.empty:
        return pd.DataFrame()
    frame = trials.copy()
    frame["counted"] = frame["counted"].astype(str).str.lower() == "true"
    frame["objects_per_scene"] = frame["objects_per_scene"].astype(int)
    rows = []
    for key, cell in frame.groupby(CELL, sort=False):
        counted = cell[cell["counted"]]
        executed = counted[~counted["outcome"].isin(NOT_EXECUTED)]
        successes = int((counted["outcome"] == "success").sum())
        steps, attempts = len(counted), len(executed)
        low, high = wilson_interval(successes, steps)
        row = dict(zip(CELL, key))
        privileged = cell["privileged"].astype(str).str.lower() == "true" if "privileged" in cell else None
        row.update(privileged=bool(privileged.any()) if privileged is not None else False,
                   steps=steps, successes=successes,
                   success_rate=successes / steps if steps else math.nan, ci95_low=low, ci95_high=high,
                   executed=attempts, executed_success_rate=successes / attempts if attempts else math.nan,
                   not_executed=steps - attempts,
                   invalid=int((~cell["counted"]).sum()), sets=cell["set_id"].nunique())
        for failure in FAILURE_TYPES:
            row[f"failures_{failure}"] = int((cell["failure_type"] == failure).sum())
        protocol = protocols.get(row["protocol"])
        if protocol is not None and protocol.kind == "quota":
            credited = counted[counted["credited"] != ""].groupby(["set_id", "credited"]).size()
            short = int((credited < protocol.successes_per_object).sum())
            row["objects_short_of_quota"] = short + _never_credited(cell, credited, protocol)
            row["short_of_quota"] = _short_list(counted, credited, protocol)
        if protocol is not None and protocol.kind == "clear":
            rounds = cell.groupby("set_id")["round"].apply(lambda r: r.astype(int).max()).sum()
            row["percent_cleared"] = 100.0 * successes / max(1, rounds * protocol.objects_per_scene)
        rows.append(row)
    return pd.DataFrame(rows)


def _short_list(counted: pd.DataFrame, credited: pd.Series, protocol: Protocol) -> str:
    """Objects below their quota with what they reached, e.g. ``051_large_clamp 7/10``, for tables."""
    tried = counted[counted["object"] != ""].groupby(["set_id", "object"]).size()
    short = []
    for (set_id, name) in tried.index:
        got = int(credited.get((set_id, name), 0))
        if got < protocol.successes_per_object:
            short.append(f"{name} {got}/{protocol.successes_per_object}")
    return "; ".join(sorted(short))


def _never_credited(cell: pd.DataFrame, credited: pd.Series, protocol: Protocol) -> int:
    """Objects a set used but never grasped (they have no credited row at all)."""
    from harness.sim import assets

    missing = 0
    for set_id, rows in cell.groupby("set_id"):
        group = rows["group"].iloc[0]
        used = protocol.objects_used or len(assets.load_object_set(group).objects)
        got = credited.loc[set_id].index.nunique() if set_id in credited.index.get_level_values(0) else 0
        missing += max(0, used - got)
    return missing


def write_summary(out: Path, summary: pd.DataFrame) -> Path:
    path = out / "summary.csv"
    tmp = out / ".summary.csv.tmp"
    summary.to_csv(tmp, index=False)
    os.replace(tmp, path)
    return path


def git_commit() -> str:
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent, capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def manifest(protocols: dict[str, Protocol], set_ids: list[str], seeds: list[int], policy: str,
             provenance: Provenance, command: list[str], notes: list[str] | None = None,
             privileged: bool = False) -> dict:
    """``privileged``: the policy declares ``needs_ground_truth`` (an oracle); every table marks it."""
    from harness import __version__

    return {
        "notes": notes or [],
        "harness_version": __version__,
        "git_commit": git_commit(),
        "command": command,
        "policy": policy,
        "privileged": privileged,
        "policy_provenance": dataclasses.asdict(provenance),
        "seeds": seeds,
        "sets": set_ids,
        "protocols": {name: {"file": str(p.source), "sha256": p.sha256, "text": p.text,
                             "effective": {k: v for k, v in p.__dict__.items() if k not in ("text", "source")}}
                      for name, p in protocols.items()},
        "machine": {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count()},
    }


def write_manifest(out: Path, data: dict) -> Path:
    path = out / "manifest.json"
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(data, indent=2, default=str))
    os.replace(tmp, path)
    return path


def short_of_quota_note(row, separator: str = " ") -> str:
    """``"<sep>N short of quota"`` for a summary row with objects below quota, else ``""``."""
    short = getattr(row, "objects_short_of_quota", 0)
    if not isinstance(short, (int, float, np.number)) or math.isnan(short) or not short:
        return ""
    return f"{separator}{int(short)} short of quota"


def chart(summary: pd.DataFrame, path: Path) -> Path:
    """Success rate per cell with its 95 % interval, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [f"{r.gripper}\nM={r.objects_per_scene} {r.group}" + short_of_quota_note(r, "\n")
              for r in summary.itertuples()]
    rates = summary["success_rate"].to_numpy() * 100
    errors = np.clip([rates - summary["ci95_low"].to_numpy() * 100, summary["ci95_high"].to_numpy() * 100 - rates], 0, None)
    figure, axis = plt.subplots(figsize=(max(4, 1.2 * len(labels)), 3.6))
    axis.bar(range(len(labels)), rates, yerr=errors, capsize=4, color="#4c78a8")
    axis.set_xticks(range(len(labels)), labels, fontsize=7)
    if "executed_success_rate" in summary:
        axis.scatter(range(len(labels)), summary["executed_success_rate"].to_numpy() * 100, marker="_", s=400,
                     color="#e45756", zorder=3, label="per executed grasp")
        axis.legend(loc="lower right", fontsize=7)
    axis.set_ylabel("success rate (%), every step")
    axis.set_ylim(0, 105)
    privileged = " (privileged: sees ground truth)" if summary.get("privileged", pd.Series([False])).any() else ""
    axis.set_title(", ".join(sorted(set(summary["protocol"]))) + " / " + ", ".join(sorted(set(summary["policy"])))
                   + privileged, fontsize=9)
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path
