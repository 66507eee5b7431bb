"""Label precision: execute labelled grasps in physics and count how many succeed.

Each scene is built as the dataset builds it (the same training-scene stream, deliberately, so
that the labels measured are those of the data; with the hand added), labelled, and
for ``per_scene`` of its labelled objects one labelled pixel and one of its admissible angles is
drawn at random and executed from the same saved physics state. A label succeeds when exactly
its own object reaches the receptacle. With ``verify_probes`` the labels are first verified in
physics as ``dataset generate --verify`` verifies them, and the pixel executed is never one of the
rehearsed probes: the precision is measured on held-out executions, not on the rehearsals that made
the labels.
"""

from __future__ import annotations

import math

import numpy as np

from harness import seeding
from harness.learning.labelling import KIND_NAMES, SYMMETRIC, LabelSettings, bin_centres
from harness.sim import assets


def measure(set_name: str, scenes: int, per_scene: int, gripper_name: str = "three-finger", seed: int = 0,
            verify_probes: int = 0, settings: LabelSettings = LabelSettings(), execute_with: str | None = None,
            verify_also: tuple[str, ...] = ()):
    """``execute_with``: the hand the labels are executed with, when not the one they were made and
    verified with (``gripper_name``); ``verify_also``: further hands each label must also pass with."""
    import pandas as pd

    from harness.contract import ImageGrasp, SceneError, surface_heights
    from harness.learning.labelling import label_observation
    from harness.progress import progress_bar
    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world, twin_world
    from harness.trials.conversion import image_to_world

    known = {s.name for s in assets.load_object_set("known").objects}
    rows = []
    for index in progress_bar(range(scenes), desc="label precision", unit="scene"):
        rng = seeding.stream(seeding.TRAINING, seed, index)
        count = int(rng.integers(1, 11))
        world = build_world(sample_specs(set_name, count, rng), gripper_name)
        scene, executor = world.scene, world.executor
        assert world.gripper is not None and executor is not None  # a world built with a gripper has both
        try:  # dropped here, not by the factory: a scene that will not settle is skipped, not one that will not build
            scene.drop(rng)
        except SceneError:
            continue
        with world:
            observation = world.camera.observe()
            segmentation = world.camera.segmentation()
        jaws = world.gripper.jaws()
        labels = label_observation(observation, segmentation, jaws, scene.arena.floor_z, settings)
        drawable = np.ones(len(labels), bool)
        if verify_probes:
            from harness.learning.verification import verify_labels

            verified = verify_labels(labels, observation, segmentation, world, jaws, scene.arena.floor_z,
                                     verify_probes, verify_also)
            drawable[verified.probes] = False
            labels, drawable = verified.labels, drawable[verified.kept]
        if execute_with is not None and execute_with != gripper_name:
            executing = twin_world(world, execute_with)
            assert executing.gripper is not None and executing.executor is not None
            scene, executor, jaws = executing.scene, executing.executor, executing.gripper.jaws()
        state = scene.save_state()
        heights = surface_heights(observation)
        objects = np.unique(labels.object_index)
        for obj in rng.permutation(objects)[:per_scene]:
            choices = np.nonzero((labels.object_index == obj) & drawable)[0]
            if not choices.size:
                continue
            row = int(rng.choice(choices))
            thetas = bin_centres()[labels.angles[row]]
            theta = float(labels.theta[row]) if labels.kind[row] != 0 else float(rng.choice(thetas))
            if labels.kind[row] == SYMMETRIC and rng.random() < 0.5:
                theta = (theta + math.pi) % (2 * math.pi)
            grasp = ImageGrasp(float(labels.cols[row]), float(labels.rows[row]), theta, float(labels.width_px[row]))
            conversion = image_to_world(grasp, observation, jaws, scene.arena.floor_z, heights=heights)
            name = scene.objects[int(obj)].name
            record = {"scene": index, "object": name, "group": "known" if name in known else "train-only",
                      "kind": KIND_NAMES[int(labels.kind[row])], "u": grasp.u, "v": grasp.v, "theta": theta,
                      "width_px": grasp.width_px}
            if conversion.grasp is None:  # not conversion.ok
                rows.append(record | {"outcome": "not_convertible", "success": False, "detail": conversion.reason})
                continue
            scene.restore_state(state)
            attempt = executor.attempt(conversion.grasp)
            success = attempt.outcome.value == "success" and attempt.transported == [name]
            rows.append(record | {"outcome": attempt.outcome.value, "success": success, "detail": attempt.detail})
    return pd.DataFrame(rows)


def summarize(rows):
    """Precision by object group and label kind, with the failure types."""
    import pandas as pd

    if rows.empty:
        return pd.DataFrame()
    tables = []
    for column in ("group", "kind"):
        table = rows.groupby(column).agg(labels=("success", "size"), precision=("success", "mean"))
        table.index = [f"{column}: {v}" for v in table.index]
        tables.append(table)
    total = pd.DataFrame({"labels": [len(rows)], "precision": [rows["success"].mean()]}, index=["all"])
    summary = pd.concat([*tables, total])
    failures = rows[~rows["success"]].groupby("outcome").size()
    summary["failures"] = ""
    summary.loc["all", "failures"] = ", ".join(f"{k} {v}" for k, v in failures.items())
    return summary
