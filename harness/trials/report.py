"""A run's report: one static HTML page (``DIR/report/index.html``) that opens from disk.

It shows what a reader of a grasp paper looks at: the table beside the paper's numbers, a chart
per protocol, success per object, the kinds of failure, and the failed attempts as the policy saw
them (``--snapshots``), with any recorded videos.
"""

from __future__ import annotations

import html
import json
import os
from pathlib import Path

import pandas as pd

from harness.trials import results

STYLE = """
/* the load check at the end marks the body with how many pictures failed to load */
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; max-width: 1200px; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f0f0f0; } td.text, th.text { text-align: left; }
.gallery { display: flex; flex-wrap: wrap; gap: 0.8em; }
.gallery figure { margin: 0; width: 320px; } .gallery img, .gallery video { width: 320px; }
figcaption { font-size: 0.8em; } .note { color: #666; font-size: 0.85em; }
"""


def _table(frame: pd.DataFrame, table_id: str, text_columns: int = 0) -> str:
    head = "".join(f'<th class="{"text" if i < text_columns else ""}">{html.escape(str(c))}</th>'
                   for i, c in enumerate(frame.columns))
    rows = "".join("<tr>" + "".join(f'<td class="{"text" if i < text_columns else ""}">{html.escape(str(v))}</td>'
                                    for i, v in enumerate(row)) + "</tr>" for row in frame.itertuples(index=False))
    return f'<table id="{table_id}"><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>'


def _paper_number(manifest: dict, row) -> str:
    reference = manifest.get("protocols", {}).get(row.protocol, {}).get("effective", {}).get("paper_reference", {})
    value = reference.get(f"{row.gripper}/{row.group}") if isinstance(reference, dict) else None
    return f"{value:.2f}" if isinstance(value, int | float) else ""


def headline_table(summary: pd.DataFrame, manifest: dict) -> pd.DataFrame:
    """Our cells beside the paper's: headline with its 95 % interval, per executed grasp, no-grasp steps,
    objects short of quota."""
    rows = []
    for r in summary.itertuples():
        rows.append({
            "protocol": r.protocol, "policy": r.policy + (" (privileged)" if str(r.privileged) == "True" else ""),
            "gripper": r.gripper, "M": r.objects_per_scene, "objects": r.group,
            "success % (every step)": f"{100 * r.success_rate:.1f} [{100 * r.ci95_low:.1f}-{100 * r.ci95_high:.1f}]",
            "steps": r.steps, "per executed grasp %": f"{100 * r.executed_success_rate:.1f} (n={r.executed})",
            "no grasp": getattr(r, "failures_no_grasp", 0),
            "short of quota": short if isinstance(short := getattr(r, "short_of_quota", ""), str) else "",
            "paper %": _paper_number(manifest, r)})
    return pd.DataFrame(rows)


def _gallery(out: Path, report: Path, trials: pd.DataFrame, limit: int = 60) -> str:
    figures = []
    for path in sorted((out / "snapshots").glob("*/*.png")):
        if path.stem.endswith("success"):
            continue
        set_id, attempt = path.parent.name, int(path.stem.split("-")[0])
        row = trials[(trials["set_id"] == set_id) & (trials["attempt"].astype(int) == attempt)]
        detail = str(row["detail"].iloc[0]) if len(row) and isinstance(row["detail"].iloc[0], str) else ""
        target = str(row["target"].iloc[0]) if len(row) and isinstance(row["target"].iloc[0], str) else ""
        outcome = path.stem.split("-", 1)[1]
        figures.append(f'<figure><img src="{html.escape(os.path.relpath(path, report))}" alt="{html.escape(outcome)}">'
                       f"<figcaption><b>{html.escape(outcome)}</b> {html.escape(set_id)} #{attempt} "
                       f"{html.escape(target)}<br>{html.escape(detail[:200])}</figcaption></figure>")
    for path in sorted(out.glob("**/*.mp4")):
        figures.append(f'<figure><video src="{html.escape(os.path.relpath(path, report))}" controls muted></video>'
                       f"<figcaption>{html.escape(path.name)}</figcaption></figure>")
    if not figures:
        return '<p class="note">No failure pictures: run with <code>--snapshots failures</code> to keep them.</p>'
    more = f'<p class="note">{len(figures) - limit} more in the snapshots folder.</p>' if len(figures) > limit else ""
    return f'<div class="gallery" id="gallery">{"".join(figures[:limit])}</div>{more}'


def write_report(out: Path) -> Path:
    """``DIR/report/index.html`` (and a chart per protocol beside it) from a run folder's tables."""
    manifest = json.loads((out / "manifest.json").read_text())
    summary = pd.read_csv(out / "summary.csv")
    trials = pd.read_csv(out / "trials.csv", dtype=str, keep_default_na=False)
    report = out / "report"
    report.mkdir(exist_ok=True)
    charts = []
    for protocol, cells in summary.groupby("protocol", sort=False):
        name = f"chart-{protocol}.png"
        results.chart(cells.reset_index(drop=True), report / name)
        charts.append(f'<img src="{name}" alt="success rate per cell, {html.escape(str(protocol))}">')
    counted = trials[trials["counted"].astype(str) == "True"]
    per_object = (counted.assign(success=counted["credited"] != "")
                  .groupby(["protocol", "gripper", "group", "object"], sort=True)["success"]
                  .agg(successes="sum", steps="count").reset_index())
    per_object["success %"] = (100 * per_object["successes"] / per_object["steps"]).round(1)
    failures = summary[["protocol", "policy", "gripper", "objects_per_scene", "group",
                        *[c for c in summary.columns if c.startswith("failures_")]]]
    failures = failures.rename(columns={c: c.removeprefix("failures_") for c in failures.columns})
    title = f"{', '.join(dict.fromkeys(summary['protocol']))}: {', '.join(dict.fromkeys(summary['policy']))}"
    notes = "".join(f'<p class="note">{html.escape(n)}</p>' for n in manifest.get("notes", []))
    finished = manifest.get("finished_at", "")
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title><style>{STYLE}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="note">Command: <code>{html.escape(" ".join(manifest.get("command", [])))}</code>; harness
{html.escape(str(manifest.get("harness_version", "")))} at {html.escape(str(manifest.get("git_commit", "")))[:12]}
{f"; finished {html.escape(finished)}" if finished else ""}. The headline counts every step the robot was asked to
grasp; the papers' numbers are per executed grasp on a real robot.</p>{notes}
<h2>Results beside the paper's</h2>
{_table(headline_table(summary, manifest), "results", 5)}
<h2>Charts</h2>
{"".join(charts)}
<h2>Failure types (steps)</h2>
{_table(failures, "failures", 5)}
<h2>Success per object</h2>
{_table(per_object, "objects", 4)}
<h2>Failed attempts, as the policy saw them</h2>
{_gallery(out, report, trials)}
<script>
window.addEventListener("load", () => {{
  const broken = [...document.images].filter(image => !image.complete || image.naturalWidth === 0);
  document.body.dataset.broken = String(broken.length);
  document.body.dataset.loaded = "yes";
}});
</script>
</body></html>
"""
    path = report / "index.html"
    path.write_text(page)
    return path
