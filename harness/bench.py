"""Benchmarks with figures for the notes: scene build and settle, rendering, raw physics.

Runs pinned to one core (``sched_setaffinity``) with Mesa's llvmpipe limited to one
thread, so figures mean "one core of this machine". Writes ``bench.json``.
"""

from __future__ import annotations

import contextlib
import json
import os
import time
from pathlib import Path
from typing import Any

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
    from harness.sim import assets
    from harness.sim.scene import sample_specs
    from harness.sim.world import World, build_world

    builds, settles, sim_seconds = [], [], []
    world: World | None = None
    for seed in seeds:
        rng = np.random.default_rng(seed)
        chosen = [assets.load_object(spec) for spec in sample_specs(set_name, objects, rng)]
        start = time.perf_counter()
        world = build_world(chosen)  # dropped below, so that building and settling are timed apart
        built = time.perf_counter()
        sim_seconds.append(world.scene.drop(rng))
        settles.append(time.perf_counter() - built)
        builds.append(built - start)
    assert world is not None
    scene = world.scene
    with world:
        rgb_fps = _rate(world.camera.rgb)
        depth_fps = _rate(world.camera.depth)
        observe_fps = _rate(world.camera.observe)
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
    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world
    from harness.trials.trial import run_trial
    from policies.oracle import OraclePolicy

    walls, sims, outcomes = [], [], []
    for seed in range(attempts):
        rng = np.random.default_rng(seed)
        with build_world(sample_specs(set_name, objects, rng), gripper, rng=rng) as world:
            assert world.executor is not None  # a world built with a gripper has one
            result = run_trial(world.executor, world.camera, OraclePolicy(), target=0 if objects == 1 else None)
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


def trial_figures(protocol_name: str, policy_name: str, gripper: str, attempts: int = 20, group: str = "known",
                  repeats: int = 3) -> dict:
    """Where a step's wall time goes, from a real set run by the protocol runner, ``repeats`` times.

    physics: inside ``mj_step``; rendering: the overhead camera; policy: ``plan``; overhead: all
    else (control and checks per tick, the depth sensor's noise, the harness's depth filter,
    conversion, checkpoints, rows). The harness's physics rate
    is steps per second of everything but rendering and policy; its ratio to the rate inside
    ``mj_step`` (the raw rate of the same scenes, in the same run) says what the harness costs.
    Figures are medians over the repeats: one slow disk write or VM pause moves a single run by
    several percent.
    """
    runs = [_one_trial_run(protocol_name, policy_name, gripper, attempts, group) for _ in range(repeats)]
    rows = [run.pop("rows") for run in runs]
    figures = {key: (float(np.median([run[key] for run in runs])) if isinstance(runs[0][key], float) else runs[0][key])
               for key in runs[0]}
    figures["repeats"] = repeats
    figures["overhead_fraction_each_run"] = [run["overhead_fraction"] for run in runs]
    figures["same_rows_every_repeat"] = all(r.equals(rows[0]) for r in rows)
    return figures


def _one_trial_run(protocol_name: str, policy_name: str, gripper: str, attempts: int, group: str,
                   options: dict[str, str] | None = None) -> dict:
    import resource
    import tempfile

    import pandas as pd

    from harness.trials import protocols
    from harness.trials.runner import TIMING_COLUMNS, SetRunner, SetSpec
    from policies.registry import make_policy

    protocol = protocols.load(protocol_name, {"max_attempts": str(attempts)})
    spec = SetSpec(protocol, policy_name, gripper, group, 0, run_id="bench")
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        (out / "sets").mkdir()
        runner = SetRunner(spec, out, lambda: make_policy(policy_name, **(options or {})))
        scene, camera = runner.scene, runner.camera
        scene.physics_seconds, scene.physics_steps, camera.render_seconds, camera.noise_seconds = 0.0, 0, 0.0, 0.0
        start = time.perf_counter()
        runner.run()
        wall = time.perf_counter() - start
        rows = pd.read_csv(runner.rows_path)
        steps, physics, rendering = scene.physics_steps, scene.physics_seconds, camera.render_seconds
        noise = camera.noise_seconds
        policy = float(rows["planning_seconds"].sum())
        tight_steps = 1000
        tight_start = time.perf_counter()
        scene.step(tight_steps)
        tight_rate = tight_steps / (time.perf_counter() - tight_start)
    count = len(rows)
    overhead = wall - physics - rendering - policy
    stepping = wall - rendering - policy
    return {
        "protocol": protocol_name, "policy": policy_name, "gripper": gripper, "steps": count,
        "executed": int((~rows["outcome"].isin(["no_grasp", "policy_error"])).sum()),
        "successes": int((rows["outcome"] == "success").sum()),
        "wall_seconds_per_step": wall / count,
        "physics_seconds_per_step": physics / count,
        "rendering_seconds_per_step": rendering / count,
        "policy_seconds_per_step": policy / count,
        "overhead_seconds_per_step": overhead / count,
        "overhead_fraction": overhead / wall,
        "depth_noise_seconds_per_step": noise / count,
        "physics_steps_per_step": steps / count,
        "raw_mj_step_per_second_in_loop": steps / physics,
        "harness_physics_steps_per_second": steps / stepping,
        "harness_over_raw_physics_time": stepping / physics,
        "raw_mj_step_per_second_tight_loop_end_state": tight_rate,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "rows": rows.drop(columns=list(TIMING_COLUMNS)),
    }


TARGETS = {"overhead_fraction": 0.03, "harness_over_raw_physics_time": 1.5, "peak_rss_mb": 1536.0}
"""The targets on the 2-core machine: overhead share (issue 17's 3 %; issue 7 asked 10 %), physics
time against raw ``mj_step`` and memory (issue 7's)."""


def trial_table(figures: dict) -> list[dict]:
    """One row per trial case, in milliseconds per step (a step: one observation, plan and, unless
    nothing was usable, one executed grasp), with the targets checked."""
    rows = []
    for key, case in figures.items():
        if not key.startswith("trial_"):
            continue
        rows.append({
            "case": f"{case['protocol']} / {case['policy']} / {case['gripper']}",
            "steps (executed)": f"{case['steps']} ({case['executed']})",
            "wall ms": round(1000 * case["wall_seconds_per_step"], 1),
            "physics ms": round(1000 * case["physics_seconds_per_step"], 1),
            "render ms": round(1000 * case["rendering_seconds_per_step"], 1),
            "policy ms": round(1000 * case["policy_seconds_per_step"], 1),
            "overhead ms": round(1000 * case["overhead_seconds_per_step"], 1),
            "of which depth noise ms": round(1000 * case.get("depth_noise_seconds_per_step", 0.0), 1),
            "overhead %": round(100 * case["overhead_fraction"], 1),
            "each run %": " ".join(f"{100 * f:.1f}" for f in case["overhead_fraction_each_run"]),
            "physics / raw": round(case["harness_over_raw_physics_time"], 2),
            "peak RSS MB": round(case["peak_rss_mb"]),
            "targets met": all(case[name] < limit for name, limit in TARGETS.items()),
        })
    return rows


def scaling_figures(workers: tuple[int, ...] = (1, 2), backend: str = "ray") -> dict:
    """Sets per minute of ``smoke`` sets (both grippers, four seeds, four successes per object) on a
    local cluster of 1 and 2 workers, and whether the rows match across worker counts and a local
    (process-pool) run of 2 workers."""
    import tempfile

    import pandas as pd

    from harness.trials import protocols
    from harness.trials.campaign import run_campaign
    from harness.trials.runner import TIMING_COLUMNS, SetSpec

    protocol = protocols.load("smoke", {"successes_per_object": "4"})
    specs = [SetSpec(protocol, "oracle", g, "known", seed, run_id="bench") for g in ("three-finger", "parallel")
             for seed in range(4)]
    figures, tables = {"backend": backend, "sets": len(specs)}, {}
    with tempfile.TemporaryDirectory() as folder:
        for run_backend, count in [(backend, n) for n in workers] + [("local", max(workers))]:
            out = Path(folder) / f"{run_backend}{count}"
            start = time.perf_counter()
            run_campaign(specs, out, workers=count, backend=run_backend, show_progress=False)
            minutes = (time.perf_counter() - start) / 60
            figures[f"sets_per_minute_{run_backend}_{count}_workers"] = len(specs) / minutes
            tables[(run_backend, count)] = pd.read_csv(out / "trials.csv", dtype=str).drop(columns=list(TIMING_COLUMNS))
    first = next(iter(tables.values()))
    figures["same_rows_across_worker_counts_and_backends"] = all(t.equals(first) for t in tables.values())
    figures["steps"] = len(first)
    return figures


def oracle_table(set_name: str, repeats: int, grippers: tuple[str, ...] = ("three-finger", "parallel")) -> list[dict]:
    """Every object of a set, ``repeats`` times at seeded random poses, per gripper: one row per attempt."""
    from harness.sim import assets
    from harness.trials.trial import grasp_once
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


def ceiling_figures(protocol_names: tuple[str, ...] = ("single", "clutter5", "clutter10"),
                    grippers: tuple[str, ...] = ("parallel", "three-finger"), attempts: int = 30) -> list[dict]:
    """Wall seconds per step of ``ceiling`` against ``oracle`` on the same sets (known objects, seed 0,
    the first ``attempts`` steps of each), and the rehearsals each ceiling step needed."""
    cases = []
    for protocol in protocol_names:
        for gripper in grippers:
            case: dict[str, Any] = {"protocol": protocol, "gripper": gripper, "steps": attempts}
            for policy in ("oracle", "ceiling"):
                run = _one_trial_run(protocol, policy, gripper, attempts, "known")
                rows = run.pop("rows")
                case[f"{policy} s/step"] = round(run["wall_seconds_per_step"], 3)
                case[f"{policy} successes"] = run["successes"]
                if policy == "ceiling":
                    rehearsals = rows["rehearsals"].astype(int)
                    case["rehearsals median"] = float(np.median(rehearsals))
                    case["rehearsals p95"] = float(np.percentile(rehearsals, 95))
                    case["rehearsals max"] = int(rehearsals.max())
            case["ceiling / oracle"] = round(case["ceiling s/step"] / case["oracle s/step"], 2)
            cases.append(case)
    return cases


BENCH_SCRIPTS = Path(__file__).resolve().parents[1] / "bench"
"""Scripts that also run against an older checkout (``--baseline``): they use only long-standing interfaces."""

ATTEMPT_TARGETS = {"single": 0.10, "clutter10": 0.15}
"""Median CPU seconds per oracle attempt on one core (issue 17)."""
VGN_CPU_PER_ATTEMPT = 0.57
"""VGN's PyBullet clear-the-bin loop on the same pile workload, one core (measured beside the harness)."""


@contextlib.contextmanager
def checkout(revision: str | None):
    """A detached worktree of ``revision`` for the length of the block (None: no checkout)."""
    import subprocess
    import tempfile

    if revision is None:
        yield None
        return
    with tempfile.TemporaryDirectory() as folder:
        tree = Path(folder) / "tree"
        subprocess.run(["git", "worktree", "add", "--detach", str(tree), revision], check=True,
                       cwd=BENCH_SCRIPTS.parent, capture_output=True)
        try:
            yield tree
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=BENCH_SCRIPTS.parent,
                           capture_output=True)


def _script(name: str, arguments: list[str], tree: Path | None, core: int | None = None):
    """Start a bench script (on ``tree``'s harness if given), optionally on a core of its own."""
    import subprocess
    import sys

    script = BENCH_SCRIPTS / name
    if not script.exists():
        raise FileNotFoundError(f"{script} is missing: --baseline runs need a checkout of the repository")
    command = [sys.executable, str(script), *arguments, *(["--tree", str(tree)] if tree else [])]

    def on_core() -> None:
        if core is not None and hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, {core})

    return subprocess.Popen(command, preexec_fn=on_core)


def attempt_figures(baseline: str | None, attempts: int = 60) -> dict:
    """CPU seconds per oracle attempt (median, one core), physics steps and simulated seconds per attempt,
    on ``single``, ``clutter10`` and the 10-round ``pile5``, for this checkout and, one after the other
    on the same core, for ``baseline``."""
    import tempfile

    figures: dict[str, Any] = {"baseline_revision": baseline, "baseline": []}
    with checkout(baseline) as tree, tempfile.TemporaryDirectory() as folder:
        for label, source in (("baseline", tree), ("now", None)):
            if label == "baseline" and tree is None:
                continue
            out = Path(folder) / f"{label}.json"
            process = _script("attempt_cost.py", ["--out", str(out), "--attempts", str(attempts)], source)
            if process.wait():
                raise RuntimeError(f"attempt_cost.py failed on {label}")
            figures[label] = json.loads(out.read_text())["cases"]
    return figures


def attempt_table(figures: dict) -> list[dict]:
    baseline = {(c["workload"], c["gripper"]): c for c in figures.get("baseline", [])}
    rows = []
    for case in figures["now"]:
        key = (case["workload"], case["gripper"])
        old = baseline.get(key)
        row: dict[str, Any] = {"workload": case["workload"], "gripper": case["gripper"],
                               "attempts": case["attempts"]}
        if old is not None:
            row["CPU s/attempt before"] = round(old["cpu_seconds_per_attempt_median"], 3)
        row["CPU s/attempt now"] = round(case["cpu_seconds_per_attempt_median"], 3)
        if old is not None:
            row["steps before"] = old["physics_steps_per_attempt_median"]
        row["steps now"] = case["physics_steps_per_attempt_median"]
        if old is not None:
            row["sim s before"] = round(old["sim_seconds_per_attempt_median"], 2)
        row["sim s now"] = round(case["sim_seconds_per_attempt_median"], 2)
        row["CPU s/step now"] = round(case["cpu_seconds_per_step_mean"], 3)
        target = ATTEMPT_TARGETS.get(case["workload"])
        row["target"] = f"<= {target:g}" if target else f"VGN {VGN_CPU_PER_ATTEMPT:g} s"
        row["met / ratio"] = (str(case["cpu_seconds_per_attempt_median"] <= target) if target
                              else f"{case['cpu_seconds_per_attempt_median'] / VGN_CPU_PER_ATTEMPT:.2f} of VGN")
        rows.append(row)
    return rows


def fidelity_figures(baseline: str, seeds: int = 3, piles: int = 20) -> dict:
    """The fixed attempts of ``bench/agreement.py`` on this checkout and on ``baseline`` (side by side, a
    core each): the confusion between their outcomes and the agreement per object."""
    import tempfile

    import pandas as pd

    with checkout(baseline) as tree, tempfile.TemporaryDirectory() as folder:
        outs = {label: Path(folder) / f"{label}.csv" for label in ("baseline", "now")}
        arguments = ["--seeds", str(seeds), "--piles", str(piles)]
        cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else [None]
        processes = [_script("agreement.py", ["--out", str(outs["baseline"]), *arguments], tree, cores[0]),
                     _script("agreement.py", ["--out", str(outs["now"]), *arguments], None, cores[-1])]
        if any(p.wait() for p in processes):
            raise RuntimeError("agreement.py failed")
        before, now = (pd.read_csv(outs[label], keep_default_na=False) for label in ("baseline", "now"))
    keys = ["case", "set", "gripper", "seed"]
    alone = before[before["case"] == "single"].merge(now[now["case"] == "single"], on=[*keys, "object"],
                                                     suffixes=("_before", "_now"))
    in_piles = before[before["case"] != "single"].merge(now[now["case"] != "single"], on=keys,
                                                        suffixes=("_before", "_now"))
    # A 10-object drop is chaotic: where the pile differs to the last bit, the oracle may plan on another
    # object, and the two attempts are not the same attempt.
    planned_alike = in_piles["object_before"] == in_piles["object_now"]
    differently_planned = int((~planned_alike).sum())
    in_piles = in_piles[planned_alike].rename(columns={"object_before": "object"}).drop(columns="object_now")
    both = pd.concat([alone, in_piles], ignore_index=True)
    both["same"] = both["outcome_before"] == both["outcome_now"]
    per_object = both.groupby(["case", "object"])["same"].mean()
    return {
        "baseline": baseline,
        "attempts": len(both),
        "planned_on_another_object": differently_planned,
        "agreement": float(both["same"].mean()),
        "agreement_by_case_and_gripper": {f"{c} / {g}": float(v) for (c, g), v
                                          in both.groupby(["case", "gripper"])["same"].mean().items()},
        "objects": len(per_object),
        "objects_at_least_95_percent": int((per_object >= 0.95).sum()),
        "lowest_object_agreement": {f"{c} / {o}": float(v) for (c, o), v in per_object.nsmallest(5).items()},
        "success_rate_before": float((both["outcome_before"] == "success").mean()),
        "success_rate_now": float((both["outcome_now"] == "success").mean()),
        "confusion": pd.crosstab(both["outcome_before"], both["outcome_now"]).to_dict(),
        "rows": both,
    }


def remote_figures(attempts: int = 30, repeats: int = 3) -> dict:
    """Wall seconds per step of ``heuristic`` in process and served over the wire (a server in another
    process, on this machine), on the same ``single`` set: what the wire adds to a step."""
    import socket
    import subprocess
    import sys
    import urllib.request

    from harness.contract import PolicyError
    from policies.remote import RemotePolicy

    with socket.socket() as probe:  # a free port, so a server left running elsewhere cannot answer instead
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    server = subprocess.Popen([sys.executable, "-m", "harness", "serve-policy", "--policy", "heuristic",
                               "--port", str(port)], stdout=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(200):
            try:
                RemotePolicy(url).info()
                break
            except (PolicyError, urllib.error.URLError):
                time.sleep(0.1)
        local = [_one_trial_run("single", "heuristic", "three-finger", attempts, "known") for _ in range(repeats)]
        remote = [_one_trial_run("single", "remote", "three-finger", attempts, "known", {"url": url})
                  for _ in range(repeats)]
    finally:
        server.terminate()
        server.wait(10)
    same = all(a.pop("rows").drop(columns=["policy", "set_id"]).equals(b.pop("rows").drop(columns=["policy", "set_id"]))
               for a, b in zip(local, remote, strict=True))
    local_wall = float(np.median([r["wall_seconds_per_step"] for r in local]))
    remote_wall = float(np.median([r["wall_seconds_per_step"] for r in remote]))
    return {"steps": local[0]["steps"], "in_process_wall_seconds_per_step": local_wall,
            "remote_wall_seconds_per_step": remote_wall,
            "added_milliseconds_per_step": 1000 * (remote_wall - local_wall),
            "same_rows": same}


def network_figures(repeats: int = 10) -> dict:
    """Parameters and CPU milliseconds per inference (batch 1, no_grad) at each network's input size."""
    import torch

    from policies.learned import COMPACT, cpu_has_bf16_matrix_units
    from policies.networks import GGCNN, AFFGANet, TriangleNet, parameter_count

    backbone, channels = COMPACT["backbone"], COMPACT["channels"]
    cases = {"affga_compact": (lambda: AFFGANet(backbone, channels=channels), (1, 3, 320, 320)),
             "triangle_compact": (lambda: TriangleNet(backbone, channels=channels), (1, 3, 320, 320)),
             "rectangle_ggcnn": (GGCNN, (1, 1, 300, 300)),
             "affga_resnet101_full": (lambda: AFFGANet("resnet101"), (1, 3, 320, 320))}
    figures: dict[str, Any] = {"torch_threads": torch.get_num_threads(), "compact": COMPACT,
                               "memory_format": "channels_last"}
    for name, (make, shape) in cases.items():
        # Module.to takes memory_format at run time; torch's stubs list no overload with it.
        network = make().eval().to(memory_format=torch.channels_last)  # type: ignore[call-overload]
        x = torch.zeros(shape).to(memory_format=torch.channels_last)
        figures[name] = {"parameters": parameter_count(network)}
        for precision in ("fp32", "bf16"):
            if precision == "bf16" and not cpu_has_bf16_matrix_units():
                continue
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16"):
                network(x)
                network(x)
                start = time.perf_counter()
                for _ in range(repeats):
                    network(x)
            figures[name][f"cpu_ms_per_inference_{precision}"] = 1000 * (time.perf_counter() - start) / repeats
    return figures


def run(out: Path, parts: tuple[str, ...] = ("scene", "grasp"), baseline: str | None = None) -> dict:
    """``attempts`` and ``fidelity`` measure this checkout against ``baseline`` (a git revision) in the same run."""
    import pandas as pd

    from harness.trials.results import git_commit, machine

    figures: dict = {"machine": machine(), "git_commit": git_commit()}
    if "fidelity" in parts:  # two processes, a core each
        if baseline is None:
            raise ValueError("--parts fidelity compares against a revision: give --baseline REV")
        fidelity = fidelity_figures(baseline)
        rows = fidelity.pop("rows")
        out.parent.mkdir(parents=True, exist_ok=True)
        rows.to_csv(out.with_name(out.stem + "_fidelity.csv"), index=False)
        figures["fidelity"] = fidelity
        confusion = pd.crosstab(rows["outcome_before"], rows["outcome_now"], margins=True)
        by_case = pd.DataFrame([{"case / gripper": k, "agreement": round(v, 3)}
                                for k, v in fidelity["agreement_by_case_and_gripper"].items()])
        out.parent.mkdir(parents=True, exist_ok=True)
        out.with_name(out.stem + "_fidelity.md").write_text(
            f"# The same oracle attempts before ({baseline}, rows) and now (columns)\n\n"
            f"{len(rows)} attempts ({fidelity['planned_on_another_object']} more where the pile settled "
            "differently and the oracle planned on another object are left out); "
            f"{100 * fidelity['agreement']:.1f} % the same outcome; "
            f"{fidelity['objects_at_least_95_percent']} of {fidelity['objects']} objects agree in at least 95 % "
            f"of their attempts. Success {100 * fidelity['success_rate_before']:.1f} % before, "
            f"{100 * fidelity['success_rate_now']:.1f} % now.\n\n"
            + confusion.to_markdown() + "\n\n" + by_case.to_markdown(index=False) + "\n")
    if "networks" in parts:  # torch uses both cores, as a policy worker would
        figures["networks"] = network_figures()
    _pin_to_one_core()
    figures["machine"]["cores_used_for_simulation"] = 1
    if "trial" in parts:  # one core: what one of two workers gets on this machine
        import torch

        torch.set_num_threads(1)
    if "scene" in parts:
        figures["scene"] = scene_figures()
    if "grasp" in parts:
        figures["grasp_single"] = grasp_figures(objects=1)
        figures["grasp_clutter10"] = grasp_figures(objects=10)
    if "trial" in parts:
        for protocol in ("single", "clutter10"):
            for policy, gripper in (("oracle", "three-finger"), ("affga", "three-finger"), ("rectangle", "parallel")):
                figures[f"trial_{protocol}_{policy}"] = trial_figures(protocol, policy, gripper)
    if "ceiling" in parts:
        figures["ceiling"] = ceiling_figures()
    if "attempts" in parts:
        figures["attempts"] = attempt_figures(baseline)
    if "remote" in parts:  # the server gets the other core, as it would on a workstation
        if hasattr(os, "sched_setaffinity"):
            os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
        figures["remote"] = remote_figures()
    if "scaling" in parts:
        if hasattr(os, "sched_setaffinity"):  # workers of their own, on every core
            os.sched_setaffinity(0, set(range(os.cpu_count() or 1)))
        figures["scaling"] = scaling_figures()
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(figures, indent=2))
    if "ceiling" in parts:
        out.with_name(out.stem + "_ceiling.md").write_text(
            "# Cost of the ceiling: wall seconds per step against the oracle's, one core\n\n"
            + pd.DataFrame(figures["ceiling"]).to_markdown(index=False) + "\n")
    if "attempts" in parts:
        out.with_name(out.stem + "_attempts.md").write_text(
            "# CPU seconds per oracle attempt, median, one core"
            + (f": before ({baseline}) and now, in one run" if baseline else "") + "\n\n"
            + pd.DataFrame(attempt_table(figures["attempts"])).to_markdown(index=False) + "\n")
    if "trial" in parts:
        table = pd.DataFrame(trial_table(figures)).to_markdown(index=False)
        limits = ", ".join(f"{name} < {limit:g}" for name, limit in TARGETS.items())
        out.with_suffix(".md").write_text(f"# Trial loop, one core per worker\n\nTargets: {limits}.\n\n{table}\n")
    return figures
