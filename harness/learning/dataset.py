"""Simulation-labelled grasp datasets: scenes of 1 to 10 objects, RGB-D, and AGA labels.

A dataset is a folder: ``dataset.json`` (what made it, with the exact command) and one
compressed ``scenes/scene_NNNNNN.npz`` per scene (RGB, depth in 0.1 mm steps, segmentation,
sparse labels, camera). Scene ``k`` depends only on ``(seed, k)``, so generation can be split
over workers, interrupted and resumed, and every tenth scene (``k % 10 == 9``) is held out for
validation. Training data must share no YCB family with ``unknown`` (``train``, or ``train_household``
for paper B's replay): a set holding an ``unknown`` object or a sibling of one (``065-b`` and ``065-a``
are one family) can be generated for evaluation only, and the training command refuses it, so that
paper A's novel objects stay novel. With ``verify_probes`` the labels are also rehearsed in physics
(:mod:`harness.learning.verification`). Scene streams: :data:`harness.seeding.TRAINING`.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from concurrent.futures import as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness import seeding
from harness.contract import CameraIntrinsics, HarnessError, JawGeometry, Observation
from harness.files import atomic_write
from harness.learning.labelling import (
    ANY,
    KIND_NAMES,
    ONE_WAY,
    SYMMETRIC,
    GraspLabels,
    LabelSettings,
    label_observation,
)
from harness.sim import assets
from harness.workers import worker_pool

DEPTH_SCALE = 10000.0
"""Depth is stored as uint16 in units of 0.1 mm."""
HELD_OUT_EVERY = 10
MANIFEST = "dataset.json"
JAWS = "jaws.npz"
"""The jaw geometry the labels were made with, so training and evaluation never build a scene."""


def is_held_out(index: int) -> bool:
    return index % HELD_OUT_EVERY == HELD_OUT_EVERY - 1


def unknown_objects() -> set[str]:
    return {spec.name for spec in assets.load_object_set("unknown").objects}


def unknown_siblings(names: set[str] | list[str]) -> list[str]:
    """The objects of ``names`` whose YCB family is in ``unknown``: a sibling teaches its family's shape."""
    families = set(assets.shared_families(names, unknown_objects()))
    return sorted(name for name in names if assets.family(name) in families)


def _leak_text(leaked: list[str]) -> str:
    families = sorted({assets.family(name) for name in leaked})
    shown = ", ".join(leaked[:5]) + (", ..." if len(leaked) > 5 else "")
    return f"holds unknown objects or their YCB siblings (families {', '.join(families)}: {shown})"


@dataclass(frozen=True)
class DatasetSpec:
    set_name: str
    scenes: int
    seed: int = 0
    min_objects: int = 1
    max_objects: int = 10
    gripper: str = "three-finger"
    """The hand whose jaws the labels are checked against."""
    evaluation_only: bool = False
    verify_probes: int = 0
    """Labelled grasps rehearsed in physics per object (:mod:`harness.learning.verification`); 0 keeps
    the geometric labels as they are."""
    verify_also: tuple[str, ...] = ()
    """Further hands every verified label must also succeed with (a network trained on it is run with both)."""


@dataclass
class Sample:
    """One stored scene."""

    observation: Observation
    segmentation: np.ndarray
    labels: GraspLabels
    objects: list[str]
    index: int
    rehearsals: Counter = field(default_factory=Counter)
    """Outcomes of the verifying rehearsals (empty for geometric labels), stored with the scene so that
    the manifest's counts survive any interruption."""


def scene_path(root: Path, index: int) -> Path:
    return Path(root) / "scenes" / f"scene_{index:06d}.npz"


def _check_spec(spec: DatasetSpec) -> None:
    object_set = assets.load_object_set(spec.set_name)
    names = {s.name for s in object_set.objects}
    leaked = unknown_siblings(names)
    if leaked and not spec.evaluation_only:
        raise HarnessError(f"object set {spec.set_name!r} {_leak_text(leaked)}; training data must share no YCB "
                           "family with 'unknown' (use train, or train_household for paper B). "
                           "Pass --evaluation-only to make a test set.")
    if not 1 <= spec.min_objects <= spec.max_objects:
        raise HarnessError(f"objects per scene must satisfy 1 <= min <= max, "
                           f"got {spec.min_objects}..{spec.max_objects}")
    if spec.max_objects > len(names):
        raise HarnessError(f"object set {spec.set_name!r} has {len(names)} objects, "
                           f"fewer than --max-objects {spec.max_objects}")
    if spec.scenes < 1:
        raise HarnessError(f"--scenes must be at least 1, got {spec.scenes}")
    from harness.learning.verification import check_hands

    check_hands(spec.verify_probes, spec.verify_also)


_JAWS: dict = {}


def jaw_geometry(gripper_name: str):
    """The gripper's jaw geometry, measured once per process from a compiled hand."""
    if gripper_name not in _JAWS:
        from harness.sim.world import build_world

        gripper = build_world([], gripper_name).gripper
        assert gripper is not None  # a world built with a gripper has one
        _JAWS[gripper_name] = gripper.jaws()
    return _JAWS[gripper_name]


def _as_stored(spec: dict) -> dict:
    """A spec as its manifest's JSON holds it (tuples as lists)."""
    return json.loads(json.dumps(spec))


def make_scene_sample(spec: DatasetSpec, index: int, settings: LabelSettings = LabelSettings()) -> Sample:
    """Build, drop, photograph and label scene ``index`` of a dataset."""
    from harness.sim.scene import sample_specs
    from harness.sim.world import build_world

    rng = seeding.stream(seeding.TRAINING, spec.seed, index)
    count = int(rng.integers(spec.min_objects, spec.max_objects + 1))
    # The hand is in the world only to rehearse; parked, it is out of the camera's view.
    hand = spec.gripper if spec.verify_probes else None
    with build_world(sample_specs(spec.set_name, count, rng), hand, rng=rng) as world:
        observation = world.camera.observe()
        segmentation = world.camera.segmentation()
        scene = world.scene
        jaws = jaw_geometry(spec.gripper)
        labels = label_observation(observation, segmentation, jaws, scene.arena.floor_z, settings)
        rehearsals: Counter = Counter()
        if spec.verify_probes:
            from harness.learning.verification import verify_labels

            verified = verify_labels(labels, observation, segmentation, world, jaws, scene.arena.floor_z,
                                     spec.verify_probes, spec.verify_also)
            labels, rehearsals = verified.labels, verified.outcomes
    return Sample(observation, segmentation, labels, [a.name for a in scene.objects], index, rehearsals)


def save_sample(sample: Sample, path: Path) -> None:
    """Write atomically, so an interrupted generation never leaves half a file."""
    intrinsics = sample.observation.intrinsics
    # Any: numpy's stubs would match the arrays against savez_compressed's allow_pickle: bool.
    arrays: dict[str, Any] = dict(
        rgb=sample.observation.rgb,
        depth=np.clip(np.round(sample.observation.depth * DEPTH_SCALE), 0, 65535).astype(np.uint16),
        segmentation=sample.segmentation.astype(np.int8),
        camera_pose=sample.observation.camera_pose,
        intrinsics=np.array([intrinsics.width, intrinsics.height, intrinsics.fx, intrinsics.fy,
                             intrinsics.cx, intrinsics.cy]),
        objects=np.array(sample.objects),
        index=np.array(sample.index),
        rehearsals=np.array(json.dumps(dict(sample.rehearsals))),
        **sample.labels.arrays(),
    )
    atomic_write(path, lambda stream: np.savez_compressed(stream, **arrays))


def load_sample(path: Path) -> Sample:
    try:
        with np.load(path) as data:
            width, height, fx, fy, cx, cy = data["intrinsics"]
            intrinsics = CameraIntrinsics(int(width), int(height), float(fx), float(fy), float(cx), float(cy))
            observation = Observation(data["rgb"], data["depth"].astype(np.float32) / DEPTH_SCALE, intrinsics,
                                      data["camera_pose"], 0.0)
            rehearsals = Counter(json.loads(str(data["rehearsals"]))) if "rehearsals" in data.files else Counter()
            return Sample(observation, data["segmentation"].astype(np.int32), GraspLabels.from_arrays(data),
                          [str(o) for o in data["objects"]], int(data["index"]), rehearsals)
    except (OSError, KeyError, ValueError) as exc:
        raise HarnessError(f"{path} is not a readable dataset scene ({exc}); delete it and run generate again") from exc


def _generate_chunk(spec: DatasetSpec, root: str, indices: list[int],
                    settings: LabelSettings) -> list[tuple[int, Counter, str]]:
    """(index, verifying rehearsals' outcomes, error) per scene."""
    done: list[tuple[int, Counter, str]] = []
    for index in indices:
        path = scene_path(Path(root), index)
        try:
            sample = make_scene_sample(spec, index, settings)
        except HarnessError as exc:
            done.append((index, Counter(), str(exc)))
            continue
        save_sample(sample, path)
        done.append((index, sample.rehearsals, ""))
    return done


def generate(spec: DatasetSpec, root: Path, workers: int = 1, command: str = "",
             settings: LabelSettings = LabelSettings()) -> dict:
    """Generate the scenes not yet on disk; return the manifest."""
    from harness.progress import progress_bar

    _check_spec(spec)
    root = Path(root)
    manifest_path = root / MANIFEST
    previous: dict[str, Any] = {}
    if manifest_path.exists():
        previous = json.loads(manifest_path.read_text())
        # A field an older manifest lacks had this version's default then.
        stored = asdict(DatasetSpec(spec.set_name, spec.scenes)) | previous.get("spec", {}) | {"scenes": spec.scenes}
        same_spec = _as_stored(asdict(spec)) == _as_stored(stored)
        if not same_spec or previous.get("labeller") != asdict(settings):
            raise HarnessError(f"{root} holds a dataset made with other settings ({previous.get('spec')}, labeller "
                               f"{previous.get('labeller')}); use a new --out folder")
    root.mkdir(parents=True, exist_ok=True)
    jaws = jaw_geometry(spec.gripper)
    manifest: dict[str, Any] = {"spec": asdict(spec), "labeller": asdict(settings), "command": command,
                "held_out": f"scene index % {HELD_OUT_EVERY} == {HELD_OUT_EVERY - 1}",
                "purpose": "evaluation" if spec.evaluation_only else "training",
                "jaws": {"file": JAWS, **{name: getattr(jaws, name) for name in JawGeometry.SCALAR_FIELDS},
                         "parts": [part.name for part in jaws.parts]}}
    if "rehearsals" in previous:
        manifest["rehearsals"] = previous["rehearsals"]
    atomic_write(manifest_path, json.dumps(manifest, indent=2))
    arrays = jaws.to_arrays()
    atomic_write(root / JAWS, lambda stream: np.savez(stream, **arrays))
    todo = [k for k in range(spec.scenes) if not scene_path(root, k).exists()]
    failures = {}
    rehearsals: Counter = Counter(previous.get("rehearsals", {}))
    chunks = [todo[i:i + 10] for i in range(0, len(todo), 10)]
    with progress_bar(total=len(todo), desc="scenes", unit="scene") as bar:
        def record(results):
            for index, outcomes, error in results:
                if error:
                    failures[index] = error
                rehearsals.update(outcomes)
                bar.update()
            if spec.verify_probes:  # the counts so far, should the run stop before its end
                atomic_write(manifest_path, json.dumps(manifest | {"rehearsals": dict(rehearsals.most_common())},
                                                       indent=2))

        if workers <= 1:
            for chunk in chunks:
                record(_generate_chunk(spec, str(root), chunk, settings))
        else:
            with worker_pool(workers) as pool:
                for future in as_completed([pool.submit(_generate_chunk, spec, str(root), c, settings)
                                            for c in chunks if c]):
                    record(future.result())
    manifest["failed_scenes"] = {str(k): v for k, v in sorted(failures.items())}
    if spec.verify_probes:
        stored = stored_rehearsals(root)  # exact even where an earlier run stopped between two records
        manifest["rehearsals"] = dict((stored if stored is not None else rehearsals).most_common())
    manifest["stored_scenes"] = len(list((root / "scenes").glob("scene_*.npz"))) if (root / "scenes").exists() else 0
    atomic_write(manifest_path, json.dumps(manifest, indent=2))
    return manifest


def stored_rehearsals(root: Path) -> Counter | None:
    """The verifying rehearsals' outcomes summed over the stored scenes; None if a scene was stored
    before scenes kept them."""
    total: Counter = Counter()
    for path in scene_files(root):
        with np.load(path) as data:
            if "rehearsals" not in data.files:
                return None
            total.update(json.loads(str(data["rehearsals"])))
    return total


def stored_jaws(root: Path) -> JawGeometry:
    """The jaw geometry a dataset's labels were made with (stored when it was generated)."""
    path = Path(root) / JAWS
    if not path.is_file():
        raise HarnessError(f"{root} has no {JAWS}: it was made before datasets kept their jaw geometry; run "
                           "`python -m harness dataset generate` with the same arguments on the folder to add it")
    with np.load(path) as arrays:
        return JawGeometry.from_arrays(arrays)


def read_manifest(root: Path) -> dict:
    path = Path(root) / MANIFEST
    if not path.is_file():
        raise HarnessError(f"{root} is not a dataset folder (no {MANIFEST}); "
                           "make one with `python -m harness dataset generate`")
    return json.loads(path.read_text())


def scene_files(root: Path, split: str = "all") -> list[Path]:
    """Stored scenes of a split: ``train`` (not held out), ``val`` (held out) or ``all``."""
    files = sorted((Path(root) / "scenes").glob("scene_*[0-9].npz"))
    index = [int(f.stem.split("_")[1]) for f in files]
    if split == "train":
        return [f for f, k in zip(files, index, strict=True) if not is_held_out(k)]
    if split == "val":
        return [f for f, k in zip(files, index, strict=True) if is_held_out(k)]
    if split == "all":
        return files
    raise HarnessError(f"split must be train, val or all, got {split!r}")


def check_training_data(root: Path) -> dict:
    """Refuse a dataset made for evaluation or whose set shares a YCB family with ``unknown``."""
    manifest = read_manifest(root)
    if manifest.get("purpose") != "training":
        raise HarnessError(f"{root} was generated for evaluation only (set {manifest['spec']['set_name']!r}); "
                           "train on a dataset of the train set")
    leaked = unknown_siblings({s.name for s in assets.load_object_set(manifest["spec"]["set_name"]).objects})
    if leaked:
        raise HarnessError(f"{root} {_leak_text(leaked)}; refusing to train on them")
    return manifest


def show(sample: Sample, every: int = 7):
    """The RGB image with the labels drawn as the papers draw them: the region tinted, and at every
    ``every``-th labelled pixel the jaw line with an arrow head at the d1 jaw (a circle for any angle)."""
    from PIL import Image, ImageDraw

    image = sample.observation.rgb.copy()
    labels = sample.labels
    image[labels.rows, labels.cols] = (0.5 * image[labels.rows, labels.cols] + [0, 127, 0]).astype(np.uint8)
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    colours = {ANY: (255, 200, 0), ONE_WAY: (255, 0, 0), SYMMETRIC: (0, 90, 255)}
    for i in range(0, len(labels), every):
        u, v, half = float(labels.cols[i]), float(labels.rows[i]), float(labels.width_px[i]) / 2
        colour = colours[int(labels.kind[i])]
        if labels.kind[i] == ANY:
            draw.ellipse([u - half, v - half, u + half, v + half], outline=colour)
            continue
        theta = float(labels.theta[i])
        du, dv = math.cos(theta) * half, -math.sin(theta) * half
        draw.line([(u - du, v - dv), (u + du, v + dv)], fill=colour, width=1)
        draw.ellipse([u + du - 2, v + dv - 2, u + du + 2, v + dv + 2], fill=colour)
        if labels.kind[i] == SYMMETRIC:
            draw.ellipse([u - du - 2, v - dv - 2, u - du + 2, v - dv + 2], fill=colour)
    kinds = ", ".join(f"{KIND_NAMES[k]} {int((labels.kind == k).sum())}" for k in KIND_NAMES)
    draw.text((8, 8), f"scene {sample.index}: {len(labels)} labelled pixels ({kinds})", fill=(0, 0, 0))
    return picture
