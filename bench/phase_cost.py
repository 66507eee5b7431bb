"""Where an attempt's physics time goes, phase by phase, one core: steps, seconds in ``mj_step``, contacts,
constraint rows and MuJoCo's own timers (the constraint solve, the projection that noslip needs, collision).

Runs one real set through the protocol runner with the oracle and puts a timer around every
``Scene.step``, attributed to the phase the executor is running (``settle``: the objects coming to rest after
the attempt; ``other``: outside attempts, the pile's drop and settling between steps).
``--noslip`` and ``--descend-speed``/``--lift-speed``/``--carry-speed``/``--lower-speed`` run the same set
as it would be with other settings, to size what a change could save before it is made; the outcomes are
printed to compare.

    python bench/phase_cost.py [--protocol single] [--gripper three-finger] [--attempts 30] [--noslip 10] \\
        [--out phases.csv]
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import dataclasses
import tempfile
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from attempt_cost import pin_to_one_core

TIMERS = {"constraint solve": "mjTIMER_CONSTRAINT", "constraint projection": "mjTIMER_POS_PROJECT",
          "narrow-phase collision": "mjTIMER_COL_NARROW", "broad-phase collision": "mjTIMER_COL_BROAD"}
"""MuJoCo's timers read, as shares of its ``mjTIMER_STEP``."""
SPEEDS = ("descend", "lift", "carry", "lower")
"""Motions whose speed (``ExecutionConfig.<phase>_speed``) a what-if may set."""


def measure(protocol_name: str, gripper: str, attempts: int, noslip: int | None,
            speeds: dict[str, float]) -> tuple[list[dict], Counter[str]]:
    import pandas as pd

    from harness.sim import execution
    from harness.sim.scene import Scene
    from harness.trials import protocols
    from harness.trials.runner import SetRunner, SetSpec
    from policies.registry import make_policy

    timer = execution.mujoco.mjtTimer  # MuJoCo as the harness loaded it (its GL backend chosen first)
    timers = {label: int(getattr(timer, name)) for label, name in TIMERS.items()}
    timers["step"] = int(timer.mjTIMER_STEP)
    totals: defaultdict[str, defaultdict[str, float]] = defaultdict(lambda: defaultdict(float))
    phase = ["other"]
    run, step, noslip_of = execution.Executor._phase, Scene.step, Scene.noslip

    def in_phase(self, name, body):
        phase[0] = name
        try:
            return run(self, name, body)
        finally:
            phase[0] = "other"

    def timed(self, count=1):
        data = self.data
        before = {label: data.timer[i].duration for label, i in timers.items()}
        start = time.perf_counter()
        step(self, count)
        row = totals[phase[0]]
        row["seconds"] += time.perf_counter() - start
        row["steps"] += count
        row["contacts"] += data.ncon * count
        row["rows"] += data.nefc * count
        for label, i in timers.items():
            row[label] += data.timer[i].duration - before[label]

    def with_noslip(self, on):
        noslip_of(self, on)
        if noslip is not None:
            self.model.opt.noslip_iterations = noslip if on else 0

    made = execution.Executor.__init__

    def with_speeds(self, *args, **kwargs):
        made(self, *args, **kwargs)
        self.config = dataclasses.replace(self.config, **speeds)

    execution.Executor._phase, Scene.step, Scene.noslip = in_phase, timed, with_noslip  # type: ignore[method-assign]
    execution.Executor.__init__ = with_speeds  # type: ignore[method-assign]
    try:
        protocol = protocols.load(protocol_name, {"max_attempts": str(attempts)})
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder)
            (out / "sets").mkdir()
            SetRunner(SetSpec(protocol, "oracle", gripper, protocol.groups[0], 0, run_id="phases"), out,
                      lambda: make_policy("oracle")).run()
            outcomes = Counter(pd.read_csv(next((out / "sets").glob("*.csv")))["outcome"])
    finally:
        execution.Executor._phase, Scene.step, Scene.noslip = run, step, noslip_of  # type: ignore[method-assign]
        execution.Executor.__init__ = made  # type: ignore[method-assign]
    count = sum(outcomes.values())
    rows = []
    for name, row in sorted(totals.items(), key=lambda item: -item[1]["seconds"]):
        steps = max(row["steps"], 1.0)
        rows.append({"phase": name, "steps_per_attempt": round(row["steps"] / count), "mj_step_s_per_attempt":
                     round(row["seconds"] / count, 4), "us_per_step": round(1e6 * row["seconds"] / steps, 1),
                     "contacts": round(row["contacts"] / steps, 1), "constraint_rows": round(row["rows"] / steps, 1),
                     **{label: round(float(np.divide(row[label], row["step"] or 1.0)), 3) for label in TIMERS}})
    return rows, outcomes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--protocol", default="single")
    parser.add_argument("--gripper", default="three-finger")
    parser.add_argument("--attempts", type=int, default=30)
    parser.add_argument("--noslip", type=int, help="noslip iterations while holding (default: the harness's)")
    for phase in SPEEDS:
        parser.add_argument(f"--{phase}-speed", type=float)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    pin_to_one_core()
    speeds = {f"{phase}_speed": value for phase in SPEEDS if (value := getattr(args, f"{phase}_speed")) is not None}
    rows, outcomes = measure(args.protocol, args.gripper, args.attempts, args.noslip, speeds)
    import pandas as pd

    table = pd.DataFrame(rows)
    print(table.to_string(index=False))
    print(f"mj_step s per attempt: {table['mj_step_s_per_attempt'].sum():.4f}; outcomes {dict(outcomes)}")
    if args.out is not None:
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
