"""CPU seconds per grasp attempt, physics steps per attempt and simulated seconds, one core.

Runs real sets through the protocol runner (the oracle, or any registered policy) and times
every ``Executor.attempt`` with the process clock. It uses only interfaces that have not
changed since the harness first ran protocols, so ``harness bench --parts attempts
--baseline REV`` runs this very file against an older checkout too: both figures then come
from one run on one machine.

    python bench/attempt_cost.py --out cost.json [--policy oracle] [--attempts 40]
"""

from __future__ import annotations

from own_checkout import use_tree

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

WORKLOADS = {
    "single": ("single", {"max_attempts": "{n}"}),
    "clutter10": ("clutter10", {"max_attempts": "{n}"}),
    "pile5": ("pile5", {"rounds": "10", "max_attempts": "{n}"}),
}
"""Workload name -> (protocol, overrides); pile5 is the 10-round pile that VGN's figures were measured on."""


def pin_to_one_core() -> None:
    os.environ["LP_NUM_THREADS"] = "1"
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def measure(workload: str, gripper: str, policy: str, attempts: int) -> dict:
    import pandas as pd

    from harness.sim.execution import Executor
    from harness.trials import protocols
    from harness.trials.runner import SetRunner, SetSpec
    from policies.registry import make_policy

    name, overrides = WORKLOADS[workload]
    protocol = protocols.load(name, {k: v.format(n=attempts) for k, v in overrides.items()})
    group = protocol.groups[0]
    cpu, steps, sims, outcomes = [], [], [], []
    original = Executor.attempt

    def timed(self, *args, **kwargs):
        before, clock = self.scene.physics_steps, time.process_time()
        record = original(self, *args, **kwargs)
        cpu.append(time.process_time() - clock)
        steps.append(self.scene.physics_steps - before)
        sims.append(record.sim_seconds)
        outcomes.append(str(record.outcome.value))
        return record

    Executor.attempt = timed  # type: ignore[method-assign]
    try:
        with tempfile.TemporaryDirectory() as folder:
            out = Path(folder)
            (out / "sets").mkdir()
            runner = SetRunner(SetSpec(protocol, policy, gripper, group, 0, run_id="bench"), out,
                               lambda: make_policy(policy))
            clock = time.process_time()
            runner.run()
            total = time.process_time() - clock
            step_count = len(pd.read_csv(next((out / "sets").glob("*.csv"))))
    finally:
        Executor.attempt = original  # type: ignore[method-assign]
    return {
        "workload": workload, "protocol": name, "group": group, "gripper": gripper, "policy": policy,
        "steps": step_count, "attempts": len(cpu),
        "cpu_seconds_per_attempt_median": statistics.median(cpu),
        "cpu_seconds_per_attempt_mean": statistics.fmean(cpu),
        "physics_steps_per_attempt_median": statistics.median(steps),
        "sim_seconds_per_attempt_median": statistics.median(sims),
        "cpu_seconds_per_step_mean": total / max(1, step_count),
        "successes": outcomes.count("success"),
        "outcomes": outcomes,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--policy", default="oracle")
    parser.add_argument("--attempts", type=int, default=40, help="steps per set (the protocol's max_attempts)")
    parser.add_argument("--workloads", nargs="+", default=list(WORKLOADS), choices=list(WORKLOADS))
    parser.add_argument("--grippers", nargs="+", default=["parallel", "three-finger"])
    parser.add_argument("--tree", type=Path, help="import the harness from this checkout, not the installed one")
    args = parser.parse_args(argv)
    if args.tree:
        use_tree(args.tree)
    pin_to_one_core()
    import harness

    cases: list[dict] = []
    for workload in args.workloads:
        for gripper in args.grippers:
            cases.append(measure(workload, gripper, args.policy, args.attempts))
            print(json.dumps({k: v for k, v in cases[-1].items() if k != "outcomes"}), file=sys.stderr)
    figures = {"harness": str(Path(harness.__file__).resolve().parent.parent), "cases": cases}
    args.out.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
