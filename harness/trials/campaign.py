"""A run: many sets, on local worker processes or a Ray cluster, with progress and final tables.

Sets are independent (each has its own scene and seed), so results do not depend on the
number of workers or the backend; ``trials.csv`` lists the sets in the run's own order.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd

from harness.contract import HarnessError, Policy, Provenance
from harness.trials import results
from harness.trials.protocol import Protocol
from harness.trials.rules import rules_for
from harness.trials.runner import SetSpec, check_output_folder, run_set
from harness.workers import worker_pool
from policies.registry import make_policy


@dataclass
class CampaignResult:
    out: Path
    trials: pd.DataFrame
    summary: pd.DataFrame


def expected_attempts(spec: SetSpec) -> int:
    """A set's attempts as its rules estimate them before it starts, for the progress bar."""
    from harness.sim import assets

    protocol = spec.protocol
    objects = protocol.objects_used or len(assets.load_object_set(spec.group).objects)
    return rules_for(protocol).planned(protocol, objects)


def longest_first(specs: list[SetSpec]) -> list[SetSpec]:
    """The sets in the order workers should take them: the costliest first (planned attempts, each
    dearer the more objects its scene holds), so that no worker is left running one long set at the end
    while the others idle. Only the schedule changes: every set's rows are its own."""
    return sorted(specs, key=lambda s: -expected_attempts(s) * (1 + 0.2 * s.protocol.objects_per_scene))


def policy_notes(specs: list[SetSpec], policy: Policy) -> list[str]:
    """What a reader of the tables must know about how the policy met the gripper and the objects."""
    notes = []
    for gripper in sorted({s.gripper for s in specs}):
        if policy.plans_for and gripper != policy.plans_for:
            notes.append(f"{specs[0].policy} plans {policy.plans_for}-jaw grasps; with the {gripper} gripper they are "
                         "executed as such (the single finger on one side, the finger pair on the other)")
    return notes + seen_in_training(specs[0].policy, policy.provenance(), sorted({s.group for s in specs}))


def seen_in_training(name: str, provenance: Provenance, groups: list[str]) -> list[str]:
    """The evaluated groups that share YCB families with the set the policy's weights were trained on
    (their card says which), which makes those objects seen, not novel."""
    from harness.sim import assets

    if not provenance.trained_on:
        return []
    training = [o.name for o in assets.load_object_set(provenance.trained_on).objects]
    notes = []
    for group in groups:
        shared = assets.shared_families(training, [o.name for o in assets.load_object_set(group).objects])
        if shared:
            notes.append(f"{name}'s weights were trained on set {provenance.trained_on!r}, which shares "
                         f"{len(shared)} YCB families with {group!r} ({', '.join(shared)}): those objects were seen "
                         "in training")
    return notes


def _count_rows(out: Path, set_ids: list[str]) -> tuple[int, int, int]:
    """Steps written so far, and of them the counted steps and the successes, as the tables count them
    (the files are flushed per attempt)."""
    import csv

    rows = counted = successes = 0
    for path in results.set_files(out, set_ids):
        if path.exists():
            with path.open(newline="") as stream:
                for row in csv.DictReader(stream):
                    rows += 1
                    if row.get("counted") == "True":
                        counted += 1
                        successes += row.get("credited", "") != ""
    return rows, counted, successes


def estimated_total(specs: list[SetSpec], rows: int, successes: int, planned: int) -> int:
    """The progress bar's total. Quota sets (paper A's) owe successes, not attempts: the successes still
    owed, at the success rate seen so far (at least 5 %), after the rows written; other kinds plan their
    attempts exactly. Never past the sets' attempt caps."""
    cap = sum(s.protocol.max_attempts for s in specs)
    if rows < 10 or any(rules_for(s.protocol).kind != "quota" for s in specs):
        return min(cap, max(planned, rows))
    owed = max(0, planned - successes)
    return min(cap, max(rows, round(rows + owed / max(successes / rows, 0.05))))


def _check_resume(out: Path, manifest: dict) -> None:
    path = out / "manifest.json"
    if not path.exists():
        return
    previous = json.loads(path.read_text())
    for key in ("sets", "policy"):
        if previous.get(key) != manifest.get(key):
            raise HarnessError(f"--resume: {out} holds a different run ({key} differs); use another --out")
    for name, info in manifest["protocols"].items():
        if previous["protocols"].get(name, {}).get("sha256") != info["sha256"]:
            raise HarnessError(f"--resume: protocol {name!r} changed since {out} was started; use another --out")


def run_campaign(specs: list[SetSpec], out: Path, workers: int = 1, backend: str = "local", resume: bool = False,
                 show_progress: bool = True, snapshots: str = "none") -> CampaignResult:
    from harness.progress import progress_bar

    if not specs:
        raise HarnessError("nothing to run: no sets")
    if resume and not (out / "manifest.json").exists():
        print(f"--resume: {out} holds no run yet (no manifest.json); starting a fresh one", file=sys.stderr)
    check_output_folder(out, resume)
    protocols: dict[str, Protocol] = {s.protocol.name: s.protocol for s in specs}
    set_ids = [s.set_id for s in specs]
    if len(set(set_ids)) != len(set_ids):
        raise HarnessError("two sets have the same id; give each a different seed, gripper or group")
    by_policy: dict[str, list[SetSpec]] = {}
    for spec in specs:
        by_policy.setdefault(spec.policy, []).append(spec)
    made = {name: make_policy(name, **dict(group[0].policy_options))  # bad names or weights fail here
            for name, group in by_policy.items()}
    first = made[specs[0].policy]
    manifest = results.manifest(protocols, set_ids, sorted({s.seed for s in specs}), specs[0].policy,
                                first.provenance(), typed_command(sys.argv),
                                [note for name, group in by_policy.items() for note in policy_notes(group, made[name])],
                                any(policy.needs_ground_truth for policy in made.values()))
    if len(made) > 1:  # a table of several policies: each one's own record
        manifest["policies"] = {name: {"privileged": policy.needs_ground_truth,
                                       "policy_provenance": asdict(policy.provenance())}
                                for name, policy in made.items()}
    if resume:
        _check_resume(out, manifest)
    started = time.time()
    previous = json.loads((out / "manifest.json").read_text()) if resume and (out / "manifest.json").exists() else {}
    manifest.update(started_at=previous.get("started_at", _stamp(started)), finished=False)
    results.write_manifest(out, manifest)

    total = sum(expected_attempts(s) for s in specs)
    bar = progress_bar(total=total, unit="attempt", desc=f"{len(specs)} set(s)", disable=not show_progress)

    def refresh() -> None:
        rows, counted, successes = _count_rows(out, set_ids)
        bar.total = estimated_total(specs, rows, successes, total)
        bar.n = rows
        bar.set_postfix_str(f"headline {100 * successes / counted:.1f}% ({successes} of {counted} counted steps)"
                            if counted else "")
        bar.update(0)  # redrawn when the bar's interval has passed (a log's is long: harness.progress)

    refresh()
    try:
        if backend == "ray":
            _run_ray(specs, out, workers, refresh, snapshots)
        elif backend == "local" and workers <= 1:
            for spec in specs:
                run_set(spec, out, on_row=lambda _row: refresh(), snapshots=snapshots)
        elif backend == "local":
            with worker_pool(workers, keep_memory=True) as pool:
                futures = [pool.submit(run_set, spec, out, None, snapshots) for spec in longest_first(specs)]
                while not all(f.done() for f in futures):
                    time.sleep(0.5)
                    refresh()
                for future in futures:
                    future.result()
        else:
            raise HarnessError(f"unknown backend {backend!r}; use local or ray")
    finally:
        refresh()
        bar.close()
    trials = results.assemble_trials(out, set_ids)
    summary = results.summarize(trials, protocols)
    results.write_summary(out, summary)
    manifest.update(finished=True, finished_at=_stamp(time.time()),
                    duration_s=round(time.time() - started + float(previous.get("duration_s", 0.0)), 1))
    results.write_manifest(out, manifest)
    write_pictures(out, summary)
    return CampaignResult(out, trials, summary)


def _stamp(seconds: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z", time.localtime(seconds))


def typed_command(argv: list[str]) -> list[str]:
    """The command as a user types it (``python -m harness ...``), not the path of ``__main__.py``."""
    if argv and Path(argv[0]).name == "__main__.py" and Path(argv[0]).parent.name == "harness":
        return ["python", "-m", "harness", *argv[1:]]
    return list(argv)


def write_pictures(out: Path, summary: pd.DataFrame) -> Path | None:
    """``summary.png`` and the HTML report of a run folder (None if it has no rows yet)."""
    from harness.trials.report import write_report

    if summary.empty:
        return None
    results.chart(summary, out / "summary.png")
    return write_report(out)


def _run_ray(specs: list[SetSpec], out: Path, workers: int, refresh, snapshots: str) -> None:
    try:
        import ray
    except ImportError as exc:
        raise HarnessError("--backend ray needs Ray: pip install -e '.[ray]'") from exc
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(num_cpus=max(1, workers), include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(run_set)
        pending = [remote.remote(spec, out, None, snapshots) for spec in longest_first(specs)]
        while pending:
            done, pending = ray.wait(pending, timeout=0.5)
            for ref in done:
                ray.get(ref)
            refresh()
    finally:
        if started_here:
            ray.shutdown()


def rebuild(out: Path) -> CampaignResult:
    """``report``: trials.csv and summary.csv again from the per-set rows, plus a chart."""

    path = out / "manifest.json"
    if not path.exists():
        raise HarnessError(f"{out} has no manifest.json: it is not a run folder")
    manifest = json.loads(path.read_text())
    protocols = {}
    for name, info in manifest["protocols"].items():
        effective = dict(info["effective"], groups=tuple(info["effective"]["groups"]))
        protocols[name] = Protocol(**effective, text=info["text"], source=Path(info["file"]))
    trials = results.assemble_trials(out, manifest["sets"])
    summary = results.summarize(trials, protocols)
    results.write_summary(out, summary)
    write_pictures(out, summary)
    return CampaignResult(out, trials, summary)
