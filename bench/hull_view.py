"""One step of a set converted twice: from the depth the camera renders (the visual meshes) and from depth
rendered from the collision hulls that physics uses.

``python -m harness assets fidelity`` says where an object's hulls stand outside its visual mesh; this
says whether that decides a step. It runs a set through the protocol runner up to step N exactly as a
table does (the same rows), and at step N converts the grasp the harness executes once more, with
heights read from a noise-free depth render in which the objects are their hulls. A grasp that the
camera's view lets through and the hulls' view refuses is one whose hand meets geometry the policy and
the harness's screen could not see.

    python bench/hull_view.py --protocol single --policy triangle --gripper three-finger --objects known --step 65
"""

from __future__ import annotations

import own_checkout  # noqa: F401  (first: this checkout's harness)

import argparse
import contextlib
import tempfile
from dataclasses import replace
from pathlib import Path
from unittest.mock import patch

import harness  # noqa: F401  (before MuJoCo, which reads MUJOCO_GL when it loads)

# isort: split
import mujoco
import numpy as np

from harness.contract import ImageGrasp, JawGeometry, Observation, surface_heights
from harness.sim.camera import OverheadCamera
from harness.sim.collision_fidelity import HULL_GROUP, hulls_opaque
from harness.trials import protocols, trial
from harness.trials import runner as runner_module
from harness.trials.conversion import Conversion, ConversionSettings
from harness.trials.runner import SetSpec, run_set
from harness.trials.trial import TrialResult


def hull_depth(camera: OverheadCamera) -> np.ndarray:
    """The overhead camera's depth with the objects drawn as their hulls (the bin and the hand as they are)."""
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[0] = option.geomgroup[HULL_GROUP] = 1
    with hulls_opaque(camera.scene.model):
        camera.renderer.update_scene(camera.scene.data, camera=camera.camera_id, scene_option=option)
    camera.renderer.enable_depth_rendering()
    try:
        return camera.renderer.render().astype(np.float32)
    finally:
        camera.renderer.disable_depth_rendering()


class _Stop(Exception):
    """Raised by the row hook once the step has been written: the set goes no further."""


class _TwoViews:
    """Counts the steps a set runs, and converts step ``step``'s executed grasp from both views."""

    def __init__(self, step: int) -> None:
        self.step, self.steps = step, 0
        self.camera: OverheadCamera | None = None
        self.floor_z = 0.0
        self.views: dict[str, Conversion] = {}
        self.run, self.convert = trial.run_trial, trial.image_to_world

    def run_trial(self, executor, camera: OverheadCamera, *rest, **options) -> TrialResult:
        self.steps, self.camera = self.steps + 1, camera
        return self.run(executor, camera, *rest, **options)

    def image_to_world(self, candidate: ImageGrasp, perceived: Observation, jaws: JawGeometry, floor_z: float,
                       settings: ConversionSettings, heights: np.ndarray | None = None) -> Conversion:
        conversion = self.convert(candidate, perceived, jaws, floor_z, settings, heights)
        if self.steps == self.step and conversion.grasp is not None and not self.views and self.camera is not None:
            hulls = replace(perceived, depth=hull_depth(self.camera))
            self.floor_z, self.views["camera"] = floor_z, conversion
            self.views["hulls"] = self.convert(candidate, hulls, jaws, floor_z, settings, surface_heights(hulls))
        return conversion


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--protocol", default="single")
    parser.add_argument("--policy", default="triangle")
    parser.add_argument("--gripper", default="three-finger")
    parser.add_argument("--objects", default="known", help="one object set")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--step", type=int, required=True, help="the step (a row's `attempt`) to convert twice")
    args = parser.parse_args()
    spec = SetSpec(protocols.load(args.protocol), args.policy, args.gripper, args.objects, args.seed,
                   run_id="hull-view")
    views, rows = _TwoViews(args.step), []

    def on_row(row: dict) -> None:
        if int(row["attempt"]) == args.step:
            rows.append(row)
            raise _Stop

    with (tempfile.TemporaryDirectory() as out, contextlib.suppress(_Stop),
          patch.object(runner_module, "run_trial", views.run_trial),
          patch.object(trial, "image_to_world", views.image_to_world)):
        run_set(spec, Path(out), on_row=on_row)
    if not rows:
        print(f"the set ended before step {args.step}")
        return
    row = rows[0]
    print(f"step {row['attempt']}: {row['target']}, {row['outcome']}; {row['detail']}")
    if not views.views:
        print("  nothing converted")
    for view, conversion in views.views.items():
        print(f"  seen from the {'visual meshes' if view == 'camera' else 'hulls'}: " +
              (f"converts, the pads closing {1000 * (conversion.grasp.depth - views.floor_z):.0f} mm above the floor"
               if conversion.grasp is not None else f"refused: {conversion.reason}"))


if __name__ == "__main__":
    main()
