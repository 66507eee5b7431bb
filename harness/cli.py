"""Command line: ``python -m harness <command>``."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Callable
from concurrent.futures import as_completed
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from harness.contract import HarnessError
from harness.sim import assets
from harness.workers import worker_pool

if TYPE_CHECKING:
    from harness.learning.labelling import LabelSettings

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
    from harness.progress import progress_bar

    failures: dict[str, str] = {}
    decomposed = 0
    with progress_bar(total=len(specs), desc="objects", unit="obj") as bar:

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
            # CoACD starts OpenMP threads: the pool spawns its workers, since a forked child can deadlock.
            with worker_pool(jobs) as pool:
                futures = {pool.submit(_build_one, spec, ship): spec.name for spec in specs}
                for future in as_completed(futures):
                    record(futures[future], future.result)
    return decomposed, failures


def cmd_assets_build(args: argparse.Namespace) -> int:
    specs = _unique_specs(args.sets)
    decomposed, failures = _build(specs, ship=not args.cache_only, jobs=args.jobs)
    where = "the user cache" if args.cache_only else assets.SHIPPED_OBJECTS_DIR
    print(f"{len(specs)} objects ready in {where}; {decomposed} decomposed now, "
          f"{len(specs) - decomposed - len(failures)} from cache")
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
        table.add_row(name, str(len(object_set.objects)), str(len(object_set.excluded)), str(object_set.path),
                      object_set.description)
    Console().print(table)
    return 0


def cmd_assets_show(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    object_set = assets.load_object_set(args.set)
    table = Table("object", "mass kg", "source", "note", title=f"{args.set}: {object_set.description}")
    for spec in object_set.objects:
        table.add_row(spec.name, "" if spec.mass_kg is None else f"{spec.mass_kg:g}", str(spec.source), spec.note or "")
    Console().print(table)
    for name, reason in dict(object_set.excluded).items():
        print(f"left out: {name}: {reason}")
    return 0


def cmd_assets_fidelity(args: argparse.Namespace) -> int:
    """``assets fidelity``: how far each object's collision hulls depart from what the camera renders."""
    import pandas as pd

    from harness.progress import progress_bar
    from harness.sim.collision_fidelity import DEEP_M, object_departure

    rows = []
    for name in args.sets:
        for spec in progress_bar(assets.load_object_set(name).objects, desc=f"{name}: objects"):
            asset = assets.load_object(spec)
            found = object_departure(asset, tolerance_m=args.tolerance_mm / 1000)
            rows.append({"set": name, "object": spec.name, "hulls": len(asset.hulls), "rays": found.rays,
                         "hull_in_front": round(found.share(found.hull_in_front), 4),
                         "deep_in_front": round(found.share(found.deep_in_front), 4),
                         "visual_only": round(found.share(found.visual_only), 4)})
    table = pd.DataFrame(rows).sort_values("hull_in_front", ascending=False)
    print(f"share of rays along the six axes where a hull stands more than {args.tolerance_mm:g} mm (deep: "
          f"{1000 * DEEP_M:g} mm) in front of the visual surface, or where only the visual mesh is hit")
    print(table.to_string(index=False))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)
        print(f"written: {args.out}")
    return 0


def write_scene_files(set_name: str, count: int, seed: int, out: Path) -> Path:
    """``scene``: build, drop and photograph a scene; write the images and a JSON description.

    Its stream is tagged :data:`harness.seeding.SCENE`, so a look at seed S shows neither training
    scene S nor evaluation set S by coincidence.
    """
    import numpy as np
    from PIL import Image

    from harness import seeding
    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world

    rng = seeding.stream(seeding.SCENE, seed)
    with build_world(sample_specs(set_name, count, rng), rng=rng) as world:
        scene = world.scene
        observation = world.camera.observe()
        segmentation = world.camera.segmentation()
    out.mkdir(parents=True, exist_ok=True)
    Image.fromarray(observation.rgb).save(out / "rgb.png")
    np.save(out / "depth.npy", observation.depth.astype(np.float32))
    Image.fromarray((segmentation + 1).astype(np.uint8)).save(out / "segmentation.png")
    # The indices are near-black as an image: a coloured preview for people, one colour per object.
    palette = np.vstack([[40, 40, 40], np.random.default_rng(0).integers(60, 256, (256, 3))]).astype(np.uint8)
    Image.fromarray(palette[(segmentation + 1).clip(0, 256)]).save(out / "segmentation_preview.png")
    description = {
        "set": set_name,
        "seed": seed,
        "settle_sim_seconds": world.settle_seconds,
        "segmentation": "pixel value = object index + 1; 0 = table, bin and receptacle",
        "intrinsics": {k: getattr(scene.camera_intrinsics, k) for k in ("width", "height", "fx", "fy", "cx", "cy")},
        "camera_pose_world_from_camera_opencv": observation.camera_pose.tolist(),
        "objects": [
            {"index": i, "name": s.name, "position": s.position.tolist(), "quaternion_wxyz": s.quaternion.tolist(),
             "in_bin": s.in_bin, "mass_kg": scene.objects[i].mass_kg}
            for i, s in enumerate(scene.states())
        ],
    }
    (out / "scene.json").write_text(json.dumps(description, indent=2))
    return out


def cmd_scene(args: argparse.Namespace) -> int:
    out = write_scene_files(args.set, args.objects, args.seed, Path(args.out))
    print(f"scene written to {out}: rgb.png, depth.npy, segmentation.png (and segmentation_preview.png), scene.json")
    return 0


def cmd_grasp(args: argparse.Namespace) -> int:
    import dataclasses

    from harness.sim.recording import AttemptRecorder
    from harness.trials.trial import grasp_once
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


def _print_summary(summary) -> None:
    from rich.console import Console
    from rich.table import Table

    if summary.empty:
        print("no attempts were made")
        return
    privileged = bool(summary["privileged"].any()) if "privileged" in summary else False
    title = "success rates: every step counts (no_grasp and policy_error too); executed: per executed grasp"
    table = Table("protocol", "policy", "gripper", "M", "objects", "steps", "success %", "95 % CI", "executed",
                  "executed %", "short of quota", "failures",
                  title=title + ("\nPRIVILEGED policy: it sees the scene's ground truth" if privileged else ""))
    for row in summary.itertuples():
        failures = ", ".join(f"{name[9:]} {getattr(row, name)}" for name in summary.columns
                             if name.startswith("failures_") and getattr(row, name))
        short = getattr(row, "short_of_quota", "")
        table.add_row(row.protocol, row.policy + (" (privileged)" if getattr(row, "privileged", False) else ""),
                      row.gripper, str(row.objects_per_scene), row.group, str(row.steps),
                      f"{100 * row.success_rate:.2f}", f"{100 * row.ci95_low:.1f}-{100 * row.ci95_high:.1f}",
                      str(row.executed), f"{100 * row.executed_success_rate:.2f}",
                      short if isinstance(short, str) and short else "-", failures or "-")
    Console(width=max(140, shutil.get_terminal_size().columns)).print(table)


def cmd_run(args: argparse.Namespace) -> int:
    from harness.trials import protocols
    from harness.trials.campaign import run_campaign
    from harness.trials.runner import SetSpec
    from policies.registry import make_policy

    protocol = protocols.load(args.protocol, protocols.parse_overrides(args.override))
    options: tuple[tuple[str, str], ...] = (("weights", str(Path(args.weights).resolve())),) if args.weights else ()
    if args.precision:
        options += (("precision", args.precision),)
    options += _policy_options(args.policy_option)
    make_policy(args.policy, **dict(options))  # bad names, options or weights fail here, before any work
    grippers = _grippers(args.gripper)
    groups = args.objects or list(protocol.groups)
    for group in groups:
        assets.load_object_set(group)
    seeds = list(range(args.seed, args.seed + args.seeds))
    run_id = f"{protocol.name}-{args.policy}"
    specs = [SetSpec(protocol, args.policy, g, group, seed, run_id=run_id, policy_options=options)
             for g in grippers for group in groups for seed in seeds]
    out = Path(args.out or f"results/{protocol.name}-{args.policy}")
    result = run_campaign(specs, out, workers=args.workers, backend=args.backend, resume=args.resume,
                          snapshots=args.snapshots)
    _print_summary(result.summary)
    for note in json.loads((out / "manifest.json").read_text()).get("notes", []):
        print(f"note: {note}")
    print(f"results in {out}: trials.csv ({len(result.trials)} steps), summary.csv, summary.png, manifest.json")
    print(f"report: {out / 'report' / 'index.html'}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from harness.trials.campaign import rebuild

    out = Path(args.dir)
    result = rebuild(out)
    _print_summary(result.summary)
    print(f"rebuilt {out}/trials.csv, {out}/summary.csv and {out}/summary.png")
    print(f"report: {out / 'report' / 'index.html'}")
    return 0


def cmd_reproduce(args: argparse.Namespace) -> int:
    from harness.trials import protocols
    from harness.trials.reproduce import reproduce
    from policies.registry import make_policy

    options = _policy_options(args.policy_option)
    for policy in args.policy:
        make_policy(policy, **dict(options))  # bad names or options fail here, before any work
    out = Path(args.out or f"results/{args.table}-{'-'.join(args.policy)}")
    layout, path = reproduce(args.table, args.policy, args.seed, out, args.workers, args.backend, args.resume,
                             protocols.parse_overrides(args.override), args.gripper, options)
    print(layout.to_string(index=False))
    print(f"paper-layout table written to {path}; all rows in {out}/trials.csv")
    print(f"report: {out / 'report' / 'index.html'}")
    return 0


def _campaign_options(parser: argparse.ArgumentParser, out_default: str, override: str) -> None:
    """The options every command that runs sets shares: workers, backend, output folder, resume, overrides."""
    parser.add_argument("--workers", type=_positive, default=1, help="worker processes, at least 1 (default 1)")
    parser.add_argument("--backend", default="local", choices=["local", "ray"],
                        help="local worker processes or a Ray cluster (default local)")
    parser.add_argument("--out", help=f"results folder (default {out_default})")
    parser.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    parser.add_argument("--override", action="append", default=[], metavar="FIELD=VALUE",
                        help=f"{override}, e.g. successes_per_object=2 (repeatable)")


def _grippers(text: str) -> tuple[str, ...]:
    """``--gripper``: one gripper's name, or ``all`` of them."""
    from harness.sim.grippers import GRIPPERS

    if text == "all":
        return tuple(sorted(GRIPPERS))
    if text not in GRIPPERS:
        raise HarnessError(f"unknown gripper {text!r}; available: {', '.join(sorted(GRIPPERS))}, all")
    return (text,)


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _policy_options(texts: list[str]) -> tuple[tuple[str, str], ...]:
    options: tuple[tuple[str, str], ...] = ()
    for text in texts:
        key, sep, value = text.partition("=")
        if not sep or not key:
            raise HarnessError(f"--policy-option {text!r}: expected KEY=VALUE, e.g. candidates=peaks")
        options += ((key, value),)
    return options


def cmd_serve_policy(args: argparse.Namespace) -> int:
    from harness.serving import make_server
    from policies.registry import make_policy

    policy = make_policy(args.policy, **dict(_policy_options(args.policy_option)))
    server = make_server(policy, args.host, args.port, quiet=not args.verbose)
    print(f"serving {args.policy} at http://{args.host}:{server.server_port} (Ctrl-C to stop); use it with "
          f"--policy remote --policy-option url=http://{args.host}:{server.server_port}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


def cmd_policies(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from policies.registry import available

    table = Table("policy", "representation", "input", "weights", "from", title="policies")
    for name, cls in sorted(available().items()):
        weights, default = "-", cls.default_weights()
        if default is not None:
            weights = str(default) if default.exists() else f"missing ({default.name}); use --weights"
        table.add_row(name, cls.representation, cls.inputs, weights, cls.__module__)
    Console(width=max(120, shutil.get_terminal_size().columns)).print(table)
    return 0


def _label_settings(args: argparse.Namespace, settings: LabelSettings) -> LabelSettings:
    """The labeller's settings with ``--axis-half-length`` and ``--every-pixel`` applied."""
    if args.every_pixel:
        settings = replace(settings, every_pixel=True)
    if args.axis_half_length is None:
        return settings
    if not args.axis_half_length > 0:
        raise HarnessError(f"--axis-half-length takes a distance in metres above 0, got {args.axis_half_length}")
    return replace(settings, axis_half_length_m=args.axis_half_length)


def _add_label_axis_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--axis-half-length", type=float, metavar="M",
                        help="label grasps at most this far from a part's centre along its axis, metres "
                             "(default: the labeller's own, 3 cm)")
    parser.add_argument("--every-pixel", action="store_true",
                        help="check the conversion at every labelled pixel and angle, not only at each band's "
                             "middle and edges (slower)")


def _verify_also(args: argparse.Namespace) -> tuple[str, ...]:
    """``--verify-also``, without repeats or the labels' own hand, checked."""
    from harness.learning.verification import check_hands

    hands = tuple(dict.fromkeys(h for h in args.verify_also if h != args.gripper))
    check_hands(args.verify, hands)
    return hands


def _add_verify_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--verify", type=int, nargs="?", const=2, default=0, metavar="PROBES",
                        help="rehearse PROBES (default 2) labelled grasps per object in physics and keep only "
                             "the labels whose nearest rehearsal succeeded")
    parser.add_argument("--verify-also", nargs="+", default=[], metavar="HAND",
                        help="with --verify: a probe counts as a success only if it also succeeds with these "
                             "hands (each in a twin of the scene), e.g. parallel")


def cmd_dataset_generate(args: argparse.Namespace) -> int:
    from harness.learning import dataset

    spec = dataset.DatasetSpec(args.set, args.scenes, args.seed, args.min_objects, args.max_objects, args.gripper,
                               args.evaluation_only, args.verify, _verify_also(args))
    if args.verify < 0:
        raise HarnessError(f"--verify takes a number of rehearsals per object (at least 1), got {args.verify}")
    command = "python -m harness " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["dataset"] else ""
    settings = _label_settings(args, dataset.LabelSettings.first() if args.first_labeller else dataset.LabelSettings())
    manifest = dataset.generate(spec, Path(args.out), args.workers, command, settings)
    if args.text:
        for path in dataset.scene_files(Path(args.out)):
            lines = dataset.load_sample(path).labels.text_lines()
            path.with_suffix(".txt").write_text("\n".join(lines) + "\n")
    failed = manifest["failed_scenes"]
    print(f"{manifest['stored_scenes']} scenes in {args.out}/scenes ({len(failed)} failed to settle, listed in "
          f"{args.out}/dataset.json); held out for validation: {manifest['held_out']}")
    if "rehearsals" in manifest:
        outcomes = ", ".join(f"{k} {v}" for k, v in manifest["rehearsals"].items())
        print(f"labels verified in physics: {outcomes}")
    return 0


def cmd_dataset_show(args: argparse.Namespace) -> int:
    from harness.learning import dataset

    dataset.read_manifest(Path(args.dir))
    path = dataset.scene_path(Path(args.dir), args.index)
    if not path.is_file():
        raise HarnessError(f"{args.dir} has no scene {args.index} ({path.name})")
    out = Path(args.out or Path(args.dir) / f"show_{args.index:06d}.png")
    dataset.show(dataset.load_sample(path), args.every).save(out)
    print(f"labels of scene {args.index} drawn in {out}")
    return 0


def cmd_dataset_precision(args: argparse.Namespace) -> int:
    from harness.learning.label_precision import measure, summarize
    from harness.learning.labelling import LabelSettings
    from harness.sim.grippers import make_gripper

    if args.execute_with is not None:
        make_gripper(args.execute_with)  # refused before the first scene is built, with the hands there are
    rows = measure(args.set, args.scenes, args.per_scene, args.gripper, args.seed, args.verify,
                   _label_settings(args, LabelSettings()), args.execute_with, _verify_also(args))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows.to_csv(out, index=False)
    print(summarize(rows).to_string())
    print(f"{len(rows)} executed labels written to {out}")
    return 0


def cmd_train(args: argparse.Namespace) -> int:
    from harness.learning.training import Recipe, train

    recipe = Recipe(args.policy, **{k: v for k, v in {
        "backbone": args.backbone, "channels": args.channels, "epochs": args.epochs, "batch_size": args.batch_size,
        "learning_rate": args.lr, "lr_halvings": args.lr_halvings, "crop": args.crop, "seed": args.seed,
        "max_scenes": args.max_scenes, "threads": args.threads, "confidence_pos_weight": args.pos_weight,
        "angle_spread_deg": args.angle_spread, "angle_loss": args.angle_loss,
        "precision": args.precision, "select_by": args.select_by, "physics_steps": args.physics_steps,
        "recheck_top": args.recheck_top, "recheck_seeds": args.recheck_seeds, "recheck_steps": args.recheck_steps,
        "loss_weights": tuple(args.loss_weights) if args.loss_weights else None}.items() if v is not None})
    out = Path(args.out or f"results/train-{args.policy}")
    command = "python -m harness " + " ".join(sys.argv[1:]) if sys.argv[1:2] == ["train"] else ""
    card = train(recipe, Path(args.data), out, resume=args.resume, command=command, workers=args.workers)
    physics = (f", physics check {100 * card['physics']['headline']:.1f} % of {card['physics']['steps']} steps"
               if card.get("physics") else "")
    if card.get("recheck"):
        figure = card["recheck"]["by_epoch"][str(card["epoch"])]
        physics += f", recheck {100 * figure['headline']:.1f} % of {figure['steps']} steps"
    print(f"kept epoch {card['epoch']}: held-out top-1 correct {100 * card['val_metric']:.1f} %{physics}; weights "
          f"{out}/{args.policy}.pt with its card {out}/{args.policy}.card.json, curve {out}/training_curve.png")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from harness.learning.calibration import Calibration, calibrate
    from harness.trials.campaign import typed_command
    from policies.learned import released_setting
    from policies.registry import make_policy

    policy = make_policy(args.policy, **({"weights": args.weights} if args.weights else {}))
    weights = Path(policy.provenance().weights or "")
    calibration = Calibration(args.option, tuple(args.values or ()), tuple(args.protocols or Calibration.protocols),
                              seeds=args.seeds, full_quota=args.full_quota)
    neutral = released_setting(policy, args.option)
    out = Path(args.out or f"results/calibrate-{args.policy}")
    record = calibrate(args.policy, _grippers(args.gripper), weights.resolve(), out, calibration, args.workers,
                       args.resume, " ".join(typed_command(sys.argv)), neutral, args.per_hand)
    for value, figures in record[f"by_{args.option}"].items():
        print(f"{args.option} {value}: headline {100 * figures['headline']:.1f} % of {figures['steps']} steps, "
              f"no_grasp {figures['no_grasp']}")
    for hand, entry in record.get("by_hand", {}).items():
        print(f"{hand}: " + ", ".join(f"{args.option} {value} {100 * rate:.1f} % of {entry['steps'][value]}"
                                      for value, rate in entry["headline"].items()) + f"; chose {entry['chosen']:g}")
    print(f"chose {args.option} {record['chosen']:g}; written on {weights.with_suffix('.card.json')}; trials in {out}")
    return 0


def cmd_evaluate(args: argparse.Namespace) -> int:
    from harness.learning import dataset
    from harness.learning.metrics import detection_metric
    from policies.registry import make_policy

    options = {"weights": args.weights} if args.weights else {}
    if args.precision:
        options["precision"] = args.precision
    policy = make_policy(args.policy, **options)
    manifest = dataset.read_manifest(Path(args.data))
    files = dataset.scene_files(Path(args.data), args.split)
    jaws = dataset.stored_jaws(Path(args.data))
    result = detection_metric(policy, files, jaws, symmetric=policy.representation == "rectangle")
    print(f"{args.policy} ({policy.provenance().precision}) on {args.data} "
          f"({args.split}, set {manifest['spec']['set_name']}): "
          f"top-1 correct {100 * result['top1_correct']:.1f} % of {result['scenes']} scenes, "
          f"{result['no_candidate']} with no candidate above 0.5")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from harness import bench

    if args.oracle_table:
        import pandas as pd

        rows = pd.DataFrame(bench.oracle_table(args.set, args.repeats))
        out = Path(args.out).with_name("oracle_attempts.csv")
        out.parent.mkdir(parents=True, exist_ok=True)
        rows.to_csv(out, index=False)
        table = rows.pivot_table(index="object", columns="gripper", values="outcome",
                                 aggfunc=lambda o: f"{(o == 'success').sum()}/{len(o)}")
        print(table.to_string())
        print(rows.groupby("gripper")["outcome"].value_counts().to_string())
        print(f"attempts written to {out}")
        return 0
    out = Path(args.out)
    if out.suffix != ".json":  # the figures are JSON; the tables beside them take the name's stem
        out = out.with_name(out.name + ".json")
    figures = bench.run(out, tuple(args.parts), args.baseline)
    for part, values in figures.items():
        if part == "machine" or part.startswith("trial_") or not isinstance(values, dict) or part == "attempts":
            continue
        table = Table("figure", "value", title=part)
        for key, value in values.items():
            table.add_row(key, f"{value:.3f}" if isinstance(value, float) else str(value))
        Console().print(table)
    if "trial" in args.parts:  # a wide table: printed as the markdown it is saved as
        print(out.with_suffix(".md").read_text())
        print(f"trial table written to {out.with_suffix('.md')}")
    for part in ("attempts", "fidelity", "ceiling"):
        if part in args.parts:
            table_path = out.with_name(f"{out.stem}_{part}.md")
            print(table_path.read_text())
            print(f"{part} table written to {table_path}")
    print(f"figures written to {out}")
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
    show = asset_commands.add_parser("show", help="list one set's objects (and those left out, with why)")
    show.add_argument("set", help="an object set (python -m harness assets list)")
    show.set_defaults(func=cmd_assets_show)
    fidelity = asset_commands.add_parser(
        "fidelity", help="how far each object's collision hulls stand outside the visual mesh the camera renders")
    fidelity.add_argument("--sets", nargs="+", default=list(DEFAULT_SETS), help="object sets to measure")
    fidelity.add_argument("--tolerance-mm", type=float, default=5.0,
                          help="a ray counts where a hull stands more than this in front of the visual surface")
    fidelity.add_argument("--out", help="also write the table as CSV here")
    fidelity.set_defaults(func=cmd_assets_fidelity)

    scene = commands.add_parser("scene", help="drop objects into the bin and write one RGB-D observation")
    scene.add_argument("--objects", type=int, default=10, help="how many objects (M)")
    scene.add_argument("--set", default="known")
    scene.add_argument("--seed", type=int, default=0)
    scene.add_argument("--out", required=True)
    scene.set_defaults(func=cmd_scene)

    run = commands.add_parser("run", help="run a protocol and write trials.csv, summary.csv, manifest.json and "
                                          "report/index.html")
    run.add_argument("--protocol", required=True,
                     help="a name in protocols/ (clutter10, clutter5, single, household150, pile5, packed5, smoke) "
                          "or a path to a .toml file")
    run.add_argument("--policy", required=True, help="a registered policy (python -m harness policies), e.g. affga, "
                                                     "oracle, ceiling, remote")
    run.add_argument("--gripper", default="three-finger", help="three-finger, parallel or all (default three-finger)")
    run.add_argument("--objects", nargs="+", metavar="SET",
                     help="object sets (default: the protocol's groups; python -m harness assets list)")
    run.add_argument("--seed", type=int, default=0, help="the first seed (default 0)")
    run.add_argument("--seeds", type=_positive, default=1, help="how many consecutive seeds, one set each (default 1)")
    _campaign_options(run, "results/PROTOCOL-POLICY", "change one protocol rule")
    run.add_argument("--weights", help="weights of a learned policy (default: its shipped weights)")
    run.add_argument("--precision", choices=["auto", "fp32", "bf16"],
                     help="learned policies' inference precision (default auto: bf16 where the CPU has bf16 units)")
    run.add_argument("--policy-option", action="append", default=[], metavar="KEY=VALUE",
                     help="a constructor option of the policy, e.g. candidates=peaks for affga, triangle or rectangle, "
                          "url=http://127.0.0.1:8765 for remote (repeatable)")
    run.add_argument("--snapshots", default="none", choices=["none", "failures", "all"],
                     help="save what the policy saw, with the chosen grasp drawn, per attempt (default none); "
                          "the report's gallery shows the failures")
    run.set_defaults(func=cmd_run)

    report = commands.add_parser("report", help="rebuild the tables, summary.png and report/index.html of a run "
                                                "folder")
    report.add_argument("dir", help="a run folder (it holds manifest.json)")
    report.set_defaults(func=cmd_report)

    reproduce = commands.add_parser(
        "reproduce", help="a paper's grid, laid out as the paper's table: table5 is paper A's Table V (single, "
                          "clutter5, clutter10 x both grippers x known/unknown), table4b paper B's Table 4 "
                          "(household150, common and adversarial objects)")
    reproduce.add_argument("table", choices=["table5", "table4b"], help="table5 (paper A) or table4b (paper B)")
    reproduce.add_argument("--policy", required=True, nargs="+", help="one or more policies: a row each")
    reproduce.add_argument("--seed", type=int, default=0, help="the sets' seed (default 0)")
    reproduce.add_argument("--gripper", nargs="+", choices=["parallel", "three-finger"],
                           help="only these of the table's grippers (default: all the paper tested)")
    reproduce.add_argument("--policy-option", action="append", default=[], metavar="KEY=VALUE",
                           help="a constructor option every listed policy takes, e.g. blur=2 for affga, triangle or "
                                "rectangle (repeatable)")
    _campaign_options(reproduce, "results/TABLE-POLICIES", "change one rule of every protocol")
    reproduce.set_defaults(func=cmd_reproduce)

    commands.add_parser("policies", help="list the registered policies").set_defaults(func=cmd_policies)

    serve = commands.add_parser("serve-policy", help="serve a registered policy to harnesses in other processes "
                                                     "(HTTP on a local socket; see harness/contract/wire.py)")
    serve.add_argument("--policy", required=True, help="a registered policy (python -m harness policies)")
    serve.add_argument("--port", type=int, default=8765, help="TCP port (default 8765; 0: any free one)")
    serve.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)")
    serve.add_argument("--policy-option", action="append", default=[], metavar="KEY=VALUE",
                       help="an option for the policy's constructor (repeatable)")
    serve.add_argument("--verbose", action="store_true", help="log every request")
    serve.set_defaults(func=cmd_serve_policy)

    grasp = commands.add_parser("grasp", help="one grasp attempt at one object, with an optional video")
    grasp.add_argument("--set", default="known")
    grasp.add_argument("--object", required=True)
    grasp.add_argument("--policy", default="oracle")
    grasp.add_argument("--gripper", default="three-finger")
    grasp.add_argument("--seed", type=int, default=0)
    grasp.add_argument("--hold", type=float, default=0.0, help="seconds to hold the object still after the lift")
    grasp.add_argument("--video", help="write an MP4 of the attempt here (and a PNG strip beside it)")
    grasp.set_defaults(func=cmd_grasp)

    data_parser = commands.add_parser("dataset", help="simulation-labelled training data")
    data_commands = data_parser.add_subparsers(dest="dataset_command", required=True)
    generate = data_commands.add_parser("generate", help="scenes of 1 to 10 objects, RGB-D and AGA labels")
    generate.add_argument("--set", default="train")
    generate.add_argument("--scenes", type=int, required=True)
    generate.add_argument("--out", required=True)
    generate.add_argument("--seed", type=int, default=0)
    generate.add_argument("--workers", type=int, default=1)
    generate.add_argument("--min-objects", type=int, default=1)
    generate.add_argument("--max-objects", type=int, default=10)
    generate.add_argument("--gripper", default="three-finger", help="the hand the labels are checked against")
    generate.add_argument("--evaluation-only", action="store_true",
                          help="allow a set with unknown objects; the training command refuses the result")
    _add_verify_arguments(generate)
    generate.add_argument("--first-labeller", action="store_true",
                          help="label as the first shipped weights' data was labelled: no width tolerance, "
                               "the conversion checked from the middle of each labelled band only")
    _add_label_axis_argument(generate)
    generate.add_argument("--text", action="store_true",
                          help="also write each scene's labels in the released text format")
    generate.set_defaults(func=cmd_dataset_generate)
    show = data_commands.add_parser("show", help="draw a scene's labels over its image")
    show.add_argument("dir")
    show.add_argument("--index", type=int, default=0)
    show.add_argument("--every", type=int, default=7, help="draw every n-th labelled pixel's grasp")
    show.add_argument("--out", help="PNG path (default DIR/show_INDEX.png)")
    show.set_defaults(func=cmd_dataset_show)
    precision = data_commands.add_parser("precision",
                                         help="execute sampled labels in physics: the labeller's precision "
                                              "(with --verify, on pixels other than the rehearsed ones)")
    precision.add_argument("--set", default="train")
    precision.add_argument("--scenes", type=int, default=20)
    precision.add_argument("--per-scene", type=int, default=4)
    precision.add_argument("--gripper", default="three-finger")
    precision.add_argument("--seed", type=int, default=0)
    _add_verify_arguments(precision)
    precision.add_argument("--execute-with", metavar="HAND",
                           help="execute the labels with this hand (default: --gripper, the one they are made for)")
    _add_label_axis_argument(precision)
    precision.add_argument("--out", default="results/label_precision.csv")
    precision.set_defaults(func=cmd_dataset_precision)

    training = commands.add_parser("train", help="train a network on a generated dataset")
    training.add_argument("--policy", required=True, choices=["affga", "triangle", "rectangle"])
    training.add_argument("--data", required=True)
    training.add_argument("--out", help="run folder (default results/train-POLICY)")
    training.add_argument("--backbone", choices=["resnet18", "resnet34", "resnet50", "resnet101"])
    training.add_argument("--channels", type=int, help="decoder and head width (256 = as released, 64 = compact)")
    training.add_argument("--epochs", type=int)
    training.add_argument("--batch-size", type=int)
    training.add_argument("--lr", type=float)
    training.add_argument("--lr-halvings", type=int, help="times the learning rate halves, evenly spread (default 4)")
    training.add_argument("--crop", type=int, help="training crop side in pixels")
    training.add_argument("--pos-weight", type=float, help="weight of labelled pixels in the confidence loss")
    training.add_argument("--angle-spread", type=float, metavar="DEG",
                          help="also count angle bins within DEG degrees of a label's as admissible in the angle "
                               "loss (default 0: the papers' one bin)")
    training.add_argument("--angle-loss", choices=["bce", "softmax"],
                          help="the angle bins' loss: the papers' sigmoid per bin (bce, the default) or a softmax over "
                               "them (softmax)")
    training.add_argument("--max-scenes", type=int, help="use only this many training scenes")
    training.add_argument("--threads", type=int)
    training.add_argument("--precision", choices=["auto", "fp32", "bf16"])
    training.add_argument("--loss-weights", type=float, nargs=3, metavar=("CONFIDENCE", "ANGLE", "WIDTH"))
    training.add_argument("--select-by", choices=["physics", "image"],
                          help="keep the epoch with the best physics check (default) or image metric")
    training.add_argument("--physics-steps", type=int, help="steps per protocol of the physics check (default 40)")
    training.add_argument("--recheck-top", type=int, metavar="K",
                          help="after the last epoch, run the physics check's best K epochs again on fresh trials "
                               "(single, clutter5, clutter10 at seeds from 200) and keep the best there (default 0: "
                               "none); with --resume, a finished run is rechecked without training again")
    training.add_argument("--recheck-seeds", type=int, help="seeds of the recheck's trials (default 2)")
    training.add_argument("--recheck-steps", type=int, help="steps per protocol and seed of the recheck (default 150)")
    training.add_argument("--workers", type=_positive, default=1, help="processes that run the recheck's trials")
    training.add_argument("--seed", type=int)
    training.add_argument("--resume", action="store_true")
    training.set_defaults(func=cmd_train)

    calibration = commands.add_parser(
        "calibrate", help="choose a learned policy's width factor, confidence blur, wider copies or angles per pixel "
                          "in physics on the train objects; writes its card")
    calibration.add_argument("--policy", required=True, choices=["affga", "triangle", "rectangle"])
    calibration.add_argument("--weights", help="weights with a card beside them (default: the shipped ones)")
    calibration.add_argument("--gripper", default="three-finger",
                             help="three-finger, parallel or all: the hands the policy is reported with")
    calibration.add_argument("--option", choices=["widen", "blur", "wider", "angles", "centre", "deeper"],
                             default="widen",
                             help="widen: the factor on every predicted width (default); blur: the confidence "
                                  "map's Gaussian blur, px; wider: each candidate followed by one this much wider; "
                                  "angles: how many distinct angles are read at each pixel; centre: 1 reads each "
                                  "confident region from its centre outwards; deeper: N executes a grasp whose "
                                  "descent something but the floor stops within N depth steps of the surface only "
                                  "where none later goes deeper (10: any grasp stopped short)")
    calibration.add_argument("--values", "--factors", type=float, nargs="+",
                             help="values to try (default: widen 0.7 0.85 1 1.15 1.3 1.45; blur 1 2 4 6 8; "
                                  "wider 1 1.25 1.5 1.75; angles 1 2 3; centre 0 1; deeper 0 1)")
    calibration.add_argument("--protocols", nargs="+", metavar="PROTOCOL",
                             help="the protocols each value runs (default: single clutter5)")
    calibration.add_argument("--seeds", type=_positive, default=1,
                             help="how many consecutive seeds from 101 each protocol runs at (default 1)")
    calibration.add_argument("--full-quota", action="store_true",
                             help="run each protocol at its own quota, as the tables do (default: 3 successes an "
                                  "object, at most 150 attempts)")
    calibration.add_argument("--per-hand", action="store_true",
                             help="also choose a value for each hand from its own trials (the policy reads its "
                                  "hand's); with one --gripper, only that hand's value is written")
    calibration.add_argument("--workers", type=_positive, default=1, help="worker processes (default 1)")
    calibration.add_argument("--out", help="trials folder (default results/calibrate-POLICY)")
    calibration.add_argument("--resume", action="store_true", help="continue an interrupted calibration in --out")
    calibration.set_defaults(func=cmd_calibrate)

    evaluate = commands.add_parser("evaluate", help="the detection metric of a policy on a dataset's scenes")
    evaluate.add_argument("--policy", required=True)
    evaluate.add_argument("--data", required=True)
    evaluate.add_argument("--split", default="all", choices=["all", "train", "val"])
    evaluate.add_argument("--weights")
    evaluate.add_argument("--precision", choices=["auto", "fp32", "bf16"])
    evaluate.set_defaults(func=cmd_evaluate)

    bench = commands.add_parser("bench", help="measure scene building, rendering and physics speed")
    bench.add_argument("--out", default="results/bench.json")
    bench.add_argument("--parts", nargs="+", default=["scene", "grasp", "networks"],
                       choices=["scene", "grasp", "networks", "trial", "ceiling", "scaling", "attempts", "fidelity",
                                "remote"],
                       help="trial: where an attempt's time goes; ceiling: its cost against the oracle's; "
                            "scaling: Ray sets per minute at 1 and 2 workers; attempts: CPU seconds per attempt "
                            "(with --baseline, before and now); fidelity: the same attempts' outcomes before "
                            "(--baseline) and now; remote: a served policy's added wall time per step")
    bench.add_argument("--baseline", metavar="REV",
                       help="a git revision to measure beside this checkout (attempts, fidelity)")
    bench.add_argument("--oracle-table", action="store_true",
                       help="instead: every object of --set, --repeats times, with both grippers and the oracle")
    bench.add_argument("--set", default="known")
    bench.add_argument("--repeats", type=int, default=5)
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    from harness.allocator import keep_freed_memory

    args = build_parser().parse_args(argv)
    keep_freed_memory()
    try:
        return args.func(args)
    except HarnessError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
