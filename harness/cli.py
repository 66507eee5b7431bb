"""Command line: ``python -m harness <command>``."""

from __future__ import annotations

import argparse
import multiprocessing
import sys
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from functools import partial
from pathlib import Path

from harness import assets
from harness.errors import HarnessError

DEFAULT_SETS = ("train", "known", "unknown", "common", "adversarial")


def _unique_specs(set_names: list[str]) -> list[assets.ObjectSpec]:
    specs: dict[str, assets.ObjectSpec] = {}
    for name in set_names:
        for spec in assets.load_object_set(name).objects:
            specs.setdefault(spec.name, spec)
    return list(specs.values())


def _build_one(spec: assets.ObjectSpec, ship: bool) -> tuple[str, bool, int]:
    destination = assets.SHIPPED_OBJECTS_DIR / f"{spec.name}.npz" if ship else None
    asset, decomposed = assets.build_object(spec, destination=destination)
    return spec.name, decomposed, len(asset.hulls)


def _build(specs: list[assets.ObjectSpec], ship: bool, jobs: int) -> tuple[int, dict[str, str]]:
    """Build specs in ``jobs`` processes; return how many were decomposed and which failed why."""
    from tqdm import tqdm

    failures: dict[str, str] = {}
    decomposed = 0
    with tqdm(total=len(specs), desc="objects", unit="obj") as bar:

        def record(name: str, outcome: Callable[[], tuple[str, bool, int]]) -> None:
            nonlocal decomposed
            try:
                _, fresh, hulls = outcome()
                decomposed += fresh
                bar.set_postfix_str(f"{name}: {hulls} hulls{' (new)' if fresh else ''}")
            except HarnessError as exc:
                failures[name] = str(exc)
            bar.update()

        if jobs <= 1:
            for spec in specs:
                record(spec.name, partial(_build_one, spec, ship))
        else:
            # CoACD starts OpenMP threads; a forked child of such a process can deadlock, so spawn.
            with ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
                futures = {pool.submit(_build_one, spec, ship): spec.name for spec in specs}
                for future in as_completed(futures):
                    record(futures[future], future.result)
    return decomposed, failures


def cmd_assets_build(args: argparse.Namespace) -> int:
    specs = _unique_specs(args.sets)
    decomposed, failures = _build(specs, ship=not args.cache_only, jobs=args.jobs)
    where = "the user cache" if args.cache_only else assets.SHIPPED_OBJECTS_DIR
    print(f"{len(specs)} objects ready in {where}; {decomposed} decomposed now, {len(specs) - decomposed - len(failures)} from cache")
    for name, reason in failures.items():
        print(f"FAILED {name}: {reason}", file=sys.stderr)
    return 1 if failures else 0


def cmd_assets_import(args: argparse.Namespace) -> int:
    object_set = assets.import_folder(Path(args.dir), args.name, scale=args.scale, density=args.density)
    _, failures = _build(object_set.objects, ship=False, jobs=args.jobs)
    object_set.objects = [s for s in object_set.objects if s.name not in failures]
    if not object_set.objects:
        raise HarnessError(f"no mesh in {args.dir} could be used: " + "; ".join(failures.values()))
    path = assets.write_set_file(object_set, excluded=failures)
    print(f"object set {args.name!r}: {len(object_set.objects)} objects, written to {path}")
    for name, reason in failures.items():
        print(f"left out {name}: {reason}", file=sys.stderr)
    return 0


def cmd_assets_list(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    table = Table("set", "objects", "left out", "file", "description")
    for name in assets.set_names():
        object_set = assets.load_object_set(name)
        table.add_row(name, str(len(object_set.objects)), str(len(object_set.excluded)), str(object_set.path), object_set.description)
    Console().print(table)
    return 0


def cmd_scene(args: argparse.Namespace) -> int:
    from harness.scene import write_scene_files

    out = write_scene_files(args.set, args.objects, args.seed, Path(args.out))
    print(f"scene written to {out}: rgb.png, depth.npy, segmentation.png, scene.json")
    return 0


def cmd_grasp(args: argparse.Namespace) -> int:
    import dataclasses
    import json

    from harness.recording import AttemptRecorder
    from harness.trial import grasp_once
    from policies.registry import make_policy

    policy = make_policy(args.policy)
    factory = AttemptRecorder if args.video else None
    result, _, recorder = grasp_once(args.set, args.object, policy, args.gripper, args.seed, factory, args.hold)
    summary = {
        "outcome": result.outcome,
        "detail": result.detail,
        "candidates": result.candidates,
        "image_grasp": dataclasses.asdict(result.candidate) if result.candidate else None,
        "eq11_and_depth": result.conversion.heights if result.conversion else None,
        "attempt": dataclasses.asdict(result.attempt) if result.attempt else None,
        "rejections": result.rejections[:10],
    }
    print(json.dumps(summary, indent=2, default=lambda value: value.value if hasattr(value, "value") else float(value)))
    if recorder is not None:
        video = Path(args.video)
        recorder.save_video(video)
        strip = recorder.save_strip(video.with_suffix(".png"))
        print(f"video written to {video}, phase strip to {strip}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from harness import bench

    figures = bench.run(Path(args.out))
    table = Table("figure", "value", title="scene benchmark (one core)")
    for key, value in figures["scene"].items():
        table.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
    Console().print(table)
    print(f"figures written to {args.out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m harness", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    asset_parser = commands.add_parser("assets", help="object meshes and object sets")
    asset_commands = asset_parser.add_subparsers(dest="assets_command", required=True)
    build = asset_commands.add_parser("build", help="(re)build decomposed objects of the default sets")
    build.add_argument("--sets", nargs="+", default=list(DEFAULT_SETS), help="object sets to build")
    build.add_argument("--jobs", type=int, default=1, help="parallel decomposition processes")
    build.add_argument("--cache-only", action="store_true", help="write to the user cache, not assets/objects")
    build.set_defaults(func=cmd_assets_build)
    imp = asset_commands.add_parser("import", help="turn a folder of OBJ/STL/PLY meshes into an object set")
    imp.add_argument("dir")
    imp.add_argument("--name", required=True)
    imp.add_argument("--scale", type=float, default=1.0, help="multiply coordinates (0.001 for millimetres)")
    imp.add_argument("--density", type=float, default=assets.DEFAULT_DENSITY_KG_M3, help="kg/m^3 for the mass rule")
    imp.add_argument("--jobs", type=int, default=1)
    imp.set_defaults(func=cmd_assets_import)
    asset_commands.add_parser("list", help="show the object sets").set_defaults(func=cmd_assets_list)

    scene = commands.add_parser("scene", help="drop objects into the bin and write one RGB-D observation")
    scene.add_argument("--objects", type=int, default=10, help="how many objects (M)")
    scene.add_argument("--set", default="known")
    scene.add_argument("--seed", type=int, default=0)
    scene.add_argument("--out", required=True)
    scene.set_defaults(func=cmd_scene)

    grasp = commands.add_parser("grasp", help="one grasp attempt at one object, with an optional video")
    grasp.add_argument("--set", default="known")
    grasp.add_argument("--object", required=True)
    grasp.add_argument("--policy", default="oracle")
    grasp.add_argument("--gripper", default="three-finger")
    grasp.add_argument("--seed", type=int, default=0)
    grasp.add_argument("--hold", type=float, default=0.0, help="seconds to hold the object still after the lift")
    grasp.add_argument("--video", help="write an MP4 of the attempt here (and a PNG strip beside it)")
    grasp.set_defaults(func=cmd_grasp)

    bench = commands.add_parser("bench", help="measure scene building, rendering and physics speed")
    bench.add_argument("--out", default="results/bench.json")
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except HarnessError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
