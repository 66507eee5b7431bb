"""Where a step's harness overhead goes: wall time inside named harness functions, per step, one core.

``python -m harness bench --parts trial`` says how much of a step is neither physics, rendering nor
the policy; this says what that is. It puts a wall-clock timer around each function below and runs
one real set through the protocol runner. Times are inclusive (a function's time holds what it calls,
rendering and physics included where it renders or steps), and the timers add about a microsecond
a call. "Python in the attempt" is an attempt's time less the physics the scene counted inside it.

    python bench/overhead_breakdown.py [--protocol single] [--policy oracle] [--gripper three-finger] \\
        [--attempts 20] [--out breakdown.csv]
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import importlib
import time
from collections import Counter, defaultdict
from pathlib import Path

from attempt_cost import pin_to_one_core

TIMED = (
    ("harness.sim.camera", "DepthNoise.apply", "the depth sensor's noise"),
    ("harness.trials.trial", "denoise_depth", "the harness's depth filter"),
    ("harness.trials.trial", "surface_heights", "surface heights from depth"),
    ("harness.trials.trial", "select_grasp", "conversion of the candidates"),
    ("harness.sim.camera", "OverheadCamera.segmentation", "segmentation (with its render)"),
    ("harness.trials.trial", "privileged_truth", "ground truth"),
    ("harness.trials.rehearsal", "Rehearsals.__init__", "rehearsal set-up (save and restore the state)"),
    ("harness.trials.runner", "SetRunner._checkpoint", "checkpoint (save, restore, write)"),
    ("harness.sim.scene", "Scene.restore_state", "restore state (reset, set, mj_forward)"),
    ("harness.trials.runner", "SetRunner._append", "the row, appended and synced"),
    ("harness.sim.camera", "OverheadCamera._render", "every render, timed here"),
)
"""(module, attribute path, what it is) of every timed function."""


def _time(owner, name: str, label: str, totals: defaultdict[str, float], calls: Counter[str]) -> None:
    function = getattr(owner, name)

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            totals[label] += time.perf_counter() - start
            calls[label] += 1

    setattr(owner, name, timed)


def _time_attempts(totals: defaultdict[str, float]) -> None:
    """An attempt's wall time less the physics inside it (the scene's own count), so that its Python shows."""
    from harness.sim.execution import Executor

    attempt = Executor.attempt

    def timed_attempt(self, *args, **kwargs):
        start, physics = time.perf_counter(), self.scene.physics_seconds
        try:
            return attempt(self, *args, **kwargs)
        finally:
            totals["Python in the attempt"] += time.perf_counter() - start - (self.scene.physics_seconds - physics)

    Executor.attempt = timed_attempt  # type: ignore[method-assign]  # a timer around it, for this run only


def breakdown(protocol: str, policy: str, gripper: str, attempts: int) -> list[dict]:
    pin_to_one_core()
    import harness  # noqa: F401 -- sets up rendering before MuJoCo is imported
    from harness.bench import _one_trial_run

    totals: defaultdict[str, float] = defaultdict(float)
    calls: Counter[str] = Counter()
    for module_name, path, label in TIMED:
        owner: object = importlib.import_module(module_name)
        *classes, name = path.split(".")
        for attribute in classes:
            owner = getattr(owner, attribute)
        _time(owner, name, label, totals, calls)
    _time_attempts(totals)
    _one_trial_run(protocol, policy, gripper, 3, "known")  # warm: caches, the renderer, the policy
    totals.clear()
    calls.clear()
    figures = _one_trial_run(protocol, policy, gripper, attempts, "known")
    steps = figures["steps"]
    rows = [{"part": name, "ms_per_step": round(1000 * figures[f"{key}_seconds_per_step"], 2), "calls_per_step": ""}
            for name, key in (("step (wall)", "wall"), ("physics (mj_step)", "physics"),
                              ("rendering", "rendering"), ("policy", "policy"), ("overhead", "overhead"))]
    rows.append({"part": "Python in the attempt", "calls_per_step": "",
                 "ms_per_step": round(1000 * totals["Python in the attempt"] / steps, 2)})
    rows += [{"part": label, "ms_per_step": round(1000 * totals[label] / steps, 2),
              "calls_per_step": round(calls[label] / steps, 2)} for _, _, label in TIMED]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", default="single")
    parser.add_argument("--policy", default="oracle")
    parser.add_argument("--gripper", default="three-finger")
    parser.add_argument("--attempts", type=int, default=20)
    parser.add_argument("--out", type=Path, default=None, help="also write the table as CSV")
    args = parser.parse_args()
    import pandas as pd

    table = pd.DataFrame(breakdown(args.protocol, args.policy, args.gripper, args.attempts))
    print(f"{args.protocol} / {args.policy} / {args.gripper}, {args.attempts} steps")
    print(table.to_string(index=False))
    if args.out is not None:
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
