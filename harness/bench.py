"""Benchmarks with figures for the notes: scene build and settle, rendering, raw physics.

Runs pinned to one core (``sched_setaffinity``) with Mesa's llvmpipe limited to one
thread, so figures mean "one core of this machine". Writes ``bench.json``.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def _pin_to_one_core() -> None:
    os.environ["LP_NUM_THREADS"] = "1"  # read when the GL library loads, which happens later
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def _rate(function, seconds: float = 2.0) -> float:
    """Calls per second of ``function`` over about ``seconds``."""
    function()
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        function()
        count += 1
    return count / (time.perf_counter() - start)


def scene_figures(set_name: str = "known", objects: int = 10, seeds: range = range(5)) -> dict:
    from harness.camera import OverheadCamera
    from harness.scene import Scene, sample_objects

    builds, settles, sim_seconds = [], [], []
    scene = None
    for seed in seeds:
        rng = np.random.default_rng(seed)
        chosen = sample_objects(set_name, objects, rng)
        start = time.perf_counter()
        scene = Scene(chosen)
        built = time.perf_counter()
        sim_seconds.append(scene.drop(rng))
        settles.append(time.perf_counter() - built)
        builds.append(built - start)
    assert scene is not None
    camera = OverheadCamera(scene)
    rgb_fps = _rate(camera.rgb)
    depth_fps = _rate(camera.depth)
    observe_fps = _rate(camera.observe)
    camera.close()
    steps = 2000
    start = time.perf_counter()
    scene.step(steps)
    raw_rate = steps / (time.perf_counter() - start)
    # The same settled scene with island sleeping off: what every object costs when awake.
    import mujoco

    flag = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
    scene.model.opt.enableflags &= ~flag
    start = time.perf_counter()
    scene.step(steps)
    awake_rate = steps / (time.perf_counter() - start)
    awake_contacts = int(scene.data.ncon)
    scene.options.configure(scene.model)
    total = np.add(builds, settles)
    return {
        "objects": objects,
        "set": set_name,
        "seeds": list(seeds),
        "build_seconds_mean": float(np.mean(builds)),
        "settle_wall_seconds_mean": float(np.mean(settles)),
        "settle_sim_seconds_mean": float(np.mean(sim_seconds)),
        "build_and_settle_seconds_mean": float(np.mean(total)),
        "build_and_settle_seconds_max": float(np.max(total)),
        "rgb_fps_640x480": rgb_fps,
        "depth_fps_640x480": depth_fps,
        "observation_fps_640x480": observe_fps,
        "raw_mj_step_per_second_settled_sleeping": raw_rate,
        "raw_mj_step_per_second_settled_awake": awake_rate,
        "realtime_factor_settled_awake": awake_rate * scene.model.opt.timestep,
        "contacts_settled_awake": awake_contacts,
    }


def grasp_figures(objects: int, attempts: int = 10, gripper: str = "three-finger", set_name: str = "known") -> dict:
    """Wall seconds per oracle attempt and simulated/real time, in scenes of ``objects`` objects."""
    from harness.camera import OverheadCamera
    from harness.execution import Executor
    from harness.grippers import make_gripper
    from harness.scene import Scene, sample_objects
    from harness.trial import run_trial
    from policies.oracle import OraclePolicy

    walls, sims, outcomes = [], [], []
    for seed in range(attempts):
        rng = np.random.default_rng(seed)
        scene = Scene(sample_objects(set_name, objects, rng), gripper=make_gripper(gripper))
        scene.drop(rng)
        camera = OverheadCamera(scene)
        result = run_trial(Executor(scene), camera, OraclePolicy(), target=0 if objects == 1 else None)
        camera.close()
        outcomes.append(result.outcome)
        if result.attempt is not None:
            walls.append(result.attempt.wall_seconds)
            sims.append(result.attempt.sim_seconds)
    return {
        "objects": objects,
        "gripper": gripper,
        "attempts": len(walls),
        "wall_seconds_per_attempt_mean": float(np.mean(walls)),
        "wall_seconds_per_attempt_max": float(np.max(walls)),
        "sim_seconds_per_attempt_mean": float(np.mean(sims)),
        "sim_to_real_ratio": float(np.sum(sims) / np.sum(walls)),
        "successes": outcomes.count("success"),
    }


def oracle_table(set_name: str, repeats: int, grippers: tuple[str, ...] = ("three-finger", "parallel")) -> list[dict]:
    """Every object of a set, ``repeats`` times at seeded random poses, per gripper: one row per attempt."""
    from harness import assets
    from harness.trial import grasp_once
    from policies.oracle import OraclePolicy

    rows = []
    for gripper in grippers:
        for spec in assets.load_object_set(set_name).objects:
            for repeat in range(repeats):
                result, _, _ = grasp_once(set_name, spec.name, OraclePolicy(), gripper, seed=1000 + repeat)
                rows.append({"gripper": gripper, "object": spec.name, "seed": 1000 + repeat, "outcome": result.outcome,
                             "detail": result.detail,
                             "wall_seconds": result.attempt.wall_seconds if result.attempt else 0.0})
    return rows


def network_figures(repeats: int = 10) -> dict:
    """Parameters and CPU milliseconds per inference (batch 1, no_grad) at each network's input size."""
    import torch

    from policies.networks import GGCNN, AFFGANet, TriangleNet, parameter_count

    from policies.learned import COMPACT

    compact = dict(COMPACT)
    backbone = compact.pop("backbone")
    cases = {"affga_compact": (lambda: AFFGANet(backbone, **compact), (1, 3, 320, 320)),
             "triangle_compact": (lambda: TriangleNet(backbone, **compact), (1, 3, 320, 320)),
             "rectangle_ggcnn": (GGCNN, (1, 1, 300, 300)),
             "affga_resnet101_full": (lambda: AFFGANet("resnet101"), (1, 3, 320, 320))}
    figures = {"torch_threads": torch.get_num_threads(), "compact": COMPACT, "memory_format": "channels_last"}
    for name, (make, shape) in cases.items():
        network = make().eval().to(memory_format=torch.channels_last)
        x = torch.zeros(shape).to(memory_format=torch.channels_last)
        with torch.no_grad():
            network(x)
            start = time.perf_counter()
            for _ in range(repeats):
                network(x)
        figures[name] = {"parameters": parameter_count(network),
                         "cpu_ms_per_inference": 1000 * (time.perf_counter() - start) / repeats}
    return figures


def run(out: Path, parts: tuple[str, ...] = ("scene", "grasp")) -> dict:
    figures: dict = {"machine": {"platform": platform.platform(), "processor": platform.processor(), "cpus": os.cpu_count()}}
    if "networks" in parts:  # torch uses both cores, as a policy worker would
        figures["networks"] = network_figures()
    _pin_to_one_core()
    figures["machine"]["cores_used_for_simulation"] = 1
    if "scene" in parts:
        figures["scene"] = scene_figures()
    if "grasp" in parts:
        figures["grasp_single"] = grasp_figures(objects=1)
        figures["grasp_clutter10"] = grasp_figures(objects=10)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2))
    return figures
