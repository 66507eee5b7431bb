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
        "raw_mj_step_per_second_settled": raw_rate,
        "realtime_factor_settled": raw_rate * scene.model.opt.timestep,
        "contacts_settled": int(scene.data.ncon),
    }


def run(out: Path) -> dict:
    _pin_to_one_core()
    figures = {
        "machine": {"platform": platform.platform(), "processor": platform.processor(), "cores_used": 1},
        "scene": scene_figures(),
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2))
    return figures
