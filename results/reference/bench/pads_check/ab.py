"""The grasp a policy's candidates give with the holding pads checked beside the jaw footprints and
without (the conversion before), state by state along a real run of the new code; where the two differ,
each is rehearsed in full physics from that state, so the two outcomes are compared on the same scene.

    python results/reference/bench/pads_check/ab.py clutter10 affga three-finger known OUT

writes OUT/ab.csv (step, the candidate index each version executes, and where they differ the
rehearsed outcomes). A one-off comparison kept with its results.
"""

from __future__ import annotations

import copy
import csv
import shutil
import sys
from dataclasses import replace
from pathlib import Path

import harness.trials.runner as runner
import harness.trials.trial as trial
from harness.contract import surface_heights
from harness.sim.camera import denoise_depth
from harness.trials.conversion import ConversionSettings, eq11_screen, image_to_world
from harness.trials.protocols import load as load_protocol
from harness.trials.rehearsal import Rehearsals


def main() -> None:
    protocol, policy, gripper, group, out = sys.argv[1:6]
    rows: list[dict] = []
    real_run_trial = trial.run_trial

    def compared(executor, camera, policy_object, **kwargs):
        floor = executor.scene.arena.floor_z
        observation = camera.observe(rgb=True, rng=copy.deepcopy(kwargs.get("depth_rng")))  # the step's own noise
        perceived = observation if camera.noise is None else replace(observation,
                                                                      depth=denoise_depth(observation.depth))
        heights = surface_heights(perceived)
        if camera.noise is not None:
            heights[heights < floor + trial.FLOOR_BAND_M] = floor
        settings = kwargs.get("settings", ConversionSettings())
        candidates = list(policy_object.plan(observation, executor.gripper.jaws(), None))
        versions = {"old": replace(executor.gripper.jaws(), pads=()), "new": executor.gripper.jaws()}

        def converter(jaws):
            return lambda candidate: image_to_world(candidate, perceived, jaws, floor, settings, heights)

        def screen(batch):
            return eq11_screen(list(batch), perceived, floor, settings, heights)

        chosen = {label: trial.select_grasp(candidates, converter(jaws), kwargs.get("confidence_threshold", 0.5),
                                            screen=screen)[0] for label, jaws in versions.items()}
        row = {"step": len(rows) + 1, **chosen}
        if chosen["old"] != chosen["new"]:
            segmentation = camera.segmentation()
            for label, jaws in versions.items():
                if chosen[label] is None:
                    row[f"{label}_outcome"] = "no_grasp"
                    continue
                rehearse = Rehearsals(executor, converter(jaws), segmentation, kwargs.get("require_target", True))
                result = rehearse(candidates[chosen[label]], stop_early=False)
                row[f"{label}_outcome"], row[f"{label}_detail"] = result.outcome, (result.detail or "")[:120]
            print(row, flush=True)
        rows.append(row)
        return real_run_trial(executor, camera, policy_object, **kwargs)

    runner.run_trial = compared
    spec = runner.SetSpec(load_protocol(protocol), policy, gripper, group, 0)
    folder = Path(out)
    shutil.rmtree(folder, ignore_errors=True)
    (folder / "sets").mkdir(parents=True)
    try:
        runner.run_set(spec, folder, threads=1)
    finally:
        with open(folder / "ab.csv", "w", newline="") as file:
            writer = csv.DictWriter(file, ["step", "old", "new", "old_outcome", "new_outcome", "old_detail",
                                           "new_detail"])
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
