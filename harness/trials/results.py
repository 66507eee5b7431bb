"""Result tables: the per-attempt rows, the success-rate summary, the manifest and the chart.

Everything here is computed from the rows alone, so ``python -m harness report DIR``
rebuilds the same tables that a run printed.
"""

from __future__ import annotations

import contextlib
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

from harness import arithmetic
from harness.contract import Provenance
from harness.files import atomic_write
from harness.trials.protocol import Protocol
from harness.trials.rules import rules_for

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
    atomic_write(out / "trials.csv", trials.to_csv(index=False))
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
        row = dict(zip(CELL, key, strict=True))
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
        if protocol is not None:  # the kind's own columns: short of quota (paper A), percent cleared (VGN)
            row.update(rules_for(protocol).summary_columns(protocol, cell))
        rows.append(row)
    return pd.DataFrame(rows)


def pooled(summary: pd.DataFrame) -> dict:
    """A summary's cells as one: the headline (successes over every counted step), its counts and the
    ``no_grasp`` steps, as the physics check and the width calibration choose by them."""
    steps, successes = int(summary["steps"].sum()), int(summary["successes"].sum())
    return {"headline": successes / steps if steps else 0.0, "steps": steps, "successes": successes,
            "no_grasp": int(summary["failures_no_grasp"].sum())}


def write_summary(out: Path, summary: pd.DataFrame) -> Path:
    path = out / "summary.csv"
    atomic_write(path, summary.to_csv(index=False))
    return path


def git_commit() -> str:
    """The harness's commit, with ``+modified`` where tracked files differ from it (so a result made
    from uncommitted code says so); "unknown" outside a git checkout."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=Path(__file__).parent, capture_output=True, text=True,
                              timeout=5, check=True).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        return commit + ("+modified" if git("status", "--porcelain", "--untracked-files=no") else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


RECORDED_PACKAGES = ("mujoco", "dm-control", "numpy", "scipy", "trimesh", "coacd", "torch")
"""Their releases change the physics and the numbers' last bits: a run records the ones it ran on."""


def machine() -> dict:
    """What a run ran on: the same commit gave other counts on another CPU model or MuJoCo release, and
    the flags of one "AMD EPYC" differ from another's (:mod:`harness.arithmetic`)."""
    from importlib import metadata

    model = platform.processor()
    with contextlib.suppress(OSError, StopIteration):  # Linux names the model; elsewhere platform's word
        model = next(line.split(":", 1)[1].strip() for line in Path("/proc/cpuinfo").read_text().splitlines()
                     if line.startswith("model name"))
    versions: dict[str, str | None] = {}
    for name in RECORDED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"platform": platform.platform(), "python": sys.version.split()[0], "cpus": os.cpu_count(),
            "cpu_model": model, "arithmetic": arithmetic.describe(), "packages": versions}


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
        "machine": machine(),
    }


def write_manifest(out: Path, data: dict) -> Path:
    path = out / "manifest.json"
    atomic_write(path, json.dumps(data, indent=2, default=str))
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
    errors = np.clip([rates - summary["ci95_low"].to_numpy() * 100, summary["ci95_high"].to_numpy() * 100 - rates],
                     0, None)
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
