"""The protocol runner: replays the papers' trial rules, one set at a time, crash-safe.

A *set* (protocol, policy, gripper, object group, seed) is the unit of work. Each set
writes ``sets/<id>.csv``, one row flushed per attempt, and a checkpoint of everything
the next attempt depends on (counters, the random generator, the full MuJoCo state).
Every attempt starts from a state that went through that checkpoint, in an interrupted
run and an uninterrupted one alike, so ``--resume`` continues exactly where it stopped.
The runner keeps only that loop; the rules of each protocol kind are :mod:`harness.trials.rules`.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from harness.contract import FailedGrasp, HarnessError, ImageGrasp, Policy, SceneError, WorldGrasp
from harness.files import OrderedWrites, atomic_write
from harness.seeding import DEPTH_NOISE, POLICY, stream
from harness.sim import assets
from harness.sim.world import build_world
from harness.trials.conversion import ConversionSettings
from harness.trials.protocol import Protocol
from harness.trials.rules import Counters, Verdict, rules_for
from harness.trials.trial import TrialResult, run_trial

if TYPE_CHECKING:
    from harness.sim.scene import Scene

FAILURES_KEPT = 10
"""Failed attempts handed to privileged policies: two rounds of the papers' five failures in a row."""


def _bare(grasp: ImageGrasp) -> ImageGrasp:
    """A grasp as the memories keep it: where, which way and how wide (its confidence is the policy's
    business)."""
    return ImageGrasp(float(grasp.u), float(grasp.v), float(grasp.theta), float(grasp.width_px))


def _fields(grasp: ImageGrasp) -> list[float]:
    return [grasp.u, grasp.v, grasp.theta, grasp.width_px]


def _point(values) -> tuple[float, float, float]:
    x, y, z = (float(value) for value in values)
    return x, y, z


def in_object(grasp: WorldGrasp, centre: np.ndarray, rotation: np.ndarray) -> tuple[float, ...]:
    """``grasp``'s point (from the centre of mass) and arrow in the frame of an object at (``centre``,
    ``rotation``): :attr:`FailedGrasp.in_object`."""
    point = rotation.T @ (np.asarray(grasp.point, float) - centre)
    arrow = rotation.T @ np.array([math.cos(grasp.yaw), math.sin(grasp.yaw), 0.0])
    return tuple(float(value) for value in (*point, *arrow))


COLUMNS = [
    "run_id", "set_id", "protocol", "policy", "gripper", "seed", "objects_per_scene", "group", "attempt", "round",
    "object", "target", "consecutive_failures", "grasp_u", "grasp_v", "grasp_theta", "grasp_width_px", "confidence",
    "world_x", "world_y", "world_z", "world_yaw", "opening_m", "depth_m", "outcome", "failure_type", "counted",
    "credited", "judged", "held_after_lift", "transported", "replaced", "retired", "privileged", "rehearsals", "detail",
    "sim_seconds", "planning_seconds", "wall_seconds",
]
TIMING_COLUMNS = ("planning_seconds", "wall_seconds")


@dataclass(frozen=True)
class SetSpec:
    protocol: Protocol
    policy: str
    gripper: str
    group: str
    seed: int
    run_id: str = ""
    policy_options: tuple[tuple[str, str], ...] = ()
    """Constructor options of the policy, e.g. (("weights", "path.pt"),)."""

    @property
    def set_id(self) -> str:
        return (f"{self.protocol.name}-{self.policy}-{self.gripper}-{self.group}"
                f"-m{self.protocol.objects_per_scene}-s{self.seed}")


def _atomic_write(path: Path, data: bytes) -> None:
    """A checkpoint is the whole or nothing: a resume after ``kill -9`` must never read half of one."""
    atomic_write(path, data)


class _Workspace:
    """The scene as the rules see it (:class:`harness.trials.rules.Workspace`). Placements draw from
    the set's generator, the same one the rules draw from, in the order the rules ask."""

    PLACEMENT_TRIES = 200
    """Random spots tried for each upright object before it is dropped instead."""

    def __init__(self, scene: Scene, rng: np.random.Generator) -> None:
        self.scene, self.rng = scene, rng

    @property
    def active(self) -> set[int]:
        return self.scene.active

    def in_bin(self, index: int) -> bool:
        return self.scene.in_bin(index)

    def in_receptacle(self, index: int) -> bool:
        return self.scene.in_receptacle(index)

    def remove(self, index: int) -> None:
        self.scene.remove(index)

    def drop(self, indices: list[int]) -> None:
        try:
            self.scene.drop(self.rng, indices)
        except SceneError:
            # Objects that keep leaving the bin are placed one by one at the centre as a last resort.
            for index in indices:
                self.scene.drop(self.rng, [index], max_redrops=6)

    def rebuild(self) -> None:
        for index in range(len(self.scene.objects)):
            self.scene.park(index)
        self.drop(sorted(self.scene.active))

    def place_upright(self, indices: list[int]) -> list[str]:
        """Packed scenes (GIGA): objects set down upright at random non-overlapping spots, then settled.
        An object with no free spot after ``PLACEMENT_TRIES`` tries is dropped in like a pile's, and said so."""
        scene = self.scene
        placed: list[tuple[np.ndarray, float]] = []
        crowded: list[int] = []
        half = scene.arena.bin_inner / 2
        for index in indices:
            radius = float(np.linalg.norm(scene.objects[index].extents[:2]) / 2)
            for _ in range(self.PLACEMENT_TRIES):
                xy = self.rng.uniform(-half + radius + 0.02, half - radius - 0.02, 2)
                if all(np.linalg.norm(xy - other) > radius + r + 0.005 for other, r in placed):
                    break
            else:
                crowded.append(index)
                continue
            placed.append((xy, radius))
            height = scene.objects[index].extents[2] / 2
            yaw = self.rng.uniform(0, 2 * np.pi)
            scene.set_object_pose(index, [xy[0], xy[1], scene.arena.floor_z + height + 0.002],
                                  [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
            scene.active.add(index)
        scene.settle()
        if not crowded:
            return []
        self.drop(crowded)
        names = ", ".join(scene.objects[i].name for i in crowded)
        return [f"no free upright spot for {names} after {self.PLACEMENT_TRIES} tries: dropped in instead"]


class SetRunner:
    """Runs one set to its end, or resumes it from its checkpoint."""

    def __init__(self, spec: SetSpec, out: Path, policy_factory: Callable[[], Policy],
                 on_row: Callable[[dict], None] | None = None, snapshots: str = "none") -> None:
        self.spec, self.protocol = spec, spec.protocol
        self.snapshots = snapshots
        self.out = out
        self.rows_path = out / "sets" / f"{spec.set_id}.csv"
        self.state_path = out / "sets" / f"{spec.set_id}.state.npz"
        self.policy = policy_factory()
        self.on_row = on_row
        self._writes: OrderedWrites
        """The set's checkpoint and row writes, while :meth:`run` runs."""
        object_set = assets.load_object_set(spec.group)
        self.rng = stream("evaluation", spec.seed)
        self.settings = ConversionSettings(jaw_clearance_m=self.protocol.jaw_clearance_m)
        used = self.protocol.objects_used or len(object_set.objects)
        if used > len(object_set.objects):
            raise HarnessError(f"protocol {self.protocol.name!r} uses {used} objects but set {spec.group!r} has "
                               f"{len(object_set.objects)}")
        chosen = sorted(int(i) for i in self.rng.permutation(len(object_set.objects))[:used])
        self.specs = [object_set.objects[i] for i in chosen]
        self.world = build_world(self.specs, spec.gripper, depth_noise=self.protocol.depth_noise)
        self.scene = self.world.scene
        self.scene.active = set()
        for index in range(len(self.specs)):
            self.scene.park(index)
        self.camera = self.world.camera
        assert self.world.executor is not None  # a world built with a gripper has one
        self.executor = self.world.executor
        self.names = [s.name for s in self.specs]
        self.workspace = _Workspace(self.scene, self.rng)
        self.blocked: list[ImageGrasp] = []
        """The grasps blocked since anything last moved (a blocked hand stops before it moves anything)."""
        self.failed: list[FailedGrasp] = []
        """The latest failed attempts (at most :data:`FAILURES_KEPT`) on objects not placed again since."""
        self.rules = rules_for(self.protocol)(self.protocol, self.names, self.rng)

    # ------------------------------------------------------------ checkpoint

    def _checkpoint(self, pending_row: dict | None) -> None:
        """Pass the state through what a checkpoint keeps, so an uninterrupted run continues exactly
        as a resumed one does, and hand the checkpoint (with the row about to be appended) to the writes."""
        state = self.scene.save_state()
        self.scene.restore_state(state)
        meta = {"counters": self.counters.__dict__, "rng": self.rng.bit_generator.state,
                "active": sorted(self.scene.active), "pending_row": pending_row,
                "blocked": [_fields(grasp) for grasp in self.blocked],
                "failed": [[_fields(f.grasp), f.object, f.outcome, list(f.centre_of_mass), list(f.in_object)]
                           for f in self.failed]}
        buffer = io.BytesIO()
        np.savez(buffer, physics=state, meta=np.array(json.dumps(meta, default=int)))
        data = buffer.getvalue()
        self._writes.submit(lambda: _atomic_write(self.state_path, data))

    def _load(self) -> bool:
        if not self.state_path.exists():
            return False
        with np.load(self.state_path) as data:
            meta = json.loads(str(data["meta"]))
            self.scene.restore_state(data["physics"])
        self.rules.state = Counters(**meta["counters"])
        self.rng.bit_generator.state = meta["rng"]
        self.scene.active = set(meta["active"])
        self.blocked = [ImageGrasp(*fields) for fields in meta.get("blocked", [])]  # older checkpoints: none
        self.failed = [FailedGrasp(ImageGrasp(*grasp), name, outcome, _point(centre), tuple(*frame))  # older: no frame
                       for grasp, name, outcome, centre, *frame in meta.get("failed", [])]
        written = self._rows_written()
        if meta["pending_row"] is not None and written < self.counters.attempt:
            self._append(meta["pending_row"])
        return True

    def _rows_written(self) -> int:
        if not self.rows_path.exists():
            return 0
        with self.rows_path.open(newline="") as stream:
            return max(0, sum(1 for _ in csv.reader(stream)) - 1)

    def _append(self, row: dict) -> None:
        """The row, appended and fsynced after the checkpoint handed over before it."""
        def append() -> None:
            new = not self.rows_path.exists()
            with self.rows_path.open("a", newline="") as stream:
                writer = csv.DictWriter(stream, fieldnames=COLUMNS)
                if new:
                    writer.writeheader()
                writer.writerow(row)
                stream.flush()
                os.fsync(stream.fileno())

        self._writes.submit(append)
        if self.on_row:
            self.on_row(row)

    # ------------------------------------------------------------ the set

    def run(self) -> None:
        """Every step's checkpoint and row are written on a thread of their own (:class:`OrderedWrites`),
        so that the next step starts while the disk confirms them; all are on disk when this returns."""
        self.rows_path.parent.mkdir(parents=True, exist_ok=True)
        with OrderedWrites() as self._writes:
            if not self._load():
                self.rules.start(self.workspace)
                self._checkpoint(None)
            while not self.rules.done:
                row = self._one_attempt()
                self._checkpoint(row)
                self._append(row)
        self.camera.close()

    @property
    def counters(self) -> Counters:
        """The rules' state, which the checkpoint keeps."""
        return self.rules.state

    def _depth_rng(self) -> np.random.Generator:
        """The depth noise of the coming step: a function of the set's seed and the step alone, so a
        resumed run draws the same noise without checkpointing a generator."""
        return stream(DEPTH_NOISE, self.spec.seed, self.counters.attempt)

    def _one_attempt(self) -> dict:
        """Observe and trial; the rules judge it; returns its row."""
        protocol = self.protocol
        target = self.rules.begin(self.workspace)
        self.policy.reset(stream(POLICY, self.spec.seed, self.counters.attempt))
        # Where each object lies before the attempt, for the memory of failures (privileged policies only).
        poses = ({self.names[i]: (self.scene.centre_of_mass(i), self.scene.object_rotation(i))
                  for i in self.scene.active} if self.policy.needs_ground_truth else {})
        result = run_trial(self.executor, self.camera, self.policy, target=target,
                           confidence_threshold=protocol.confidence_threshold, settings=self.settings,
                           timeout_s=protocol.policy_timeout_s, rgb=True if self.snapshots != "none" else None,
                           require_target=protocol.require_target, depth_rng=self._depth_rng(),
                           blocked=self.blocked, failed=self.failed,
                           multiple_counts=protocol.multiple_counts_as_success,
                           shallow_last=protocol.shallow_grasps_last)
        verdict = self.rules.settle(result, self.workspace)
        grasp = result.candidate
        # Both kept as a checkpoint keeps them, so that a resumed run sees the same.
        if result.outcome == "blocked" and not verdict.replaced and grasp is not None:
            self.blocked.append(_bare(grasp))
        else:
            self.blocked = []
        placed = set(verdict.replaced) | set(verdict.retired)
        self.failed = [f for f in self.failed if f.object not in placed]
        if (grasp is not None and result.attempt is not None and verdict.credited is None and verdict.counted
                and result.target in poses and result.target not in placed):
            centre, rotation = poses[result.target]
            world = result.conversion.grasp if result.conversion is not None else None
            self.failed.append(FailedGrasp(_bare(grasp), result.target, result.outcome, _point(centre),
                                           in_object(world, centre, rotation) if world is not None else ()))
        self.failed = self.failed[-FAILURES_KEPT:]
        self._snapshot(result, verdict.credited is not None)
        return self._row(result, verdict)

    def _snapshot(self, result: TrialResult, success: bool) -> None:
        """``--snapshots failures|all``: what the policy saw, with the chosen grasp drawn on it."""
        if self.snapshots == "none" or (self.snapshots == "failures" and success) or result.observation is None:
            return
        from harness.trials.trial import draw_grasp

        folder = self.out / "snapshots" / self.spec.set_id
        folder.mkdir(parents=True, exist_ok=True)
        outcome = "success" if success else result.outcome
        image = draw_grasp(result.observation.rgb, result.candidate, f"#{self.counters.attempt} {outcome}")
        image.save(folder / f"{self.counters.attempt:04d}-{outcome}.png")

    def _row(self, result: TrialResult, verdict: Verdict) -> dict:
        spec, candidate = self.spec, result.candidate
        grasp = result.conversion.grasp if result.conversion and result.conversion.grasp else None
        attempt = result.attempt
        credited = verdict.credited
        success = credited is not None
        detail = "; ".join(text for text in (result.detail, "" if success or not result.rejections
                                             else "refused first: " + "; ".join(result.rejections)) if text)[:300]
        if verdict.notes:  # after the cut, so that a placement's note is never lost
            detail = "; ".join(text for text in (detail, *verdict.notes) if text)
        return {
            "run_id": spec.run_id, "set_id": spec.set_id, "protocol": self.protocol.name, "policy": spec.policy,
            "gripper": spec.gripper, "seed": spec.seed, "objects_per_scene": self.protocol.objects_per_scene,
            "group": spec.group, "attempt": self.counters.attempt, "round": self.counters.round,
            "object": verdict.focus or "", "target": result.target or "",
            "consecutive_failures": verdict.consecutive,
            "grasp_u": _num(candidate.u if candidate else None), "grasp_v": _num(candidate.v if candidate else None),
            "grasp_theta": _num(candidate.theta if candidate else None),
            "grasp_width_px": _num(candidate.width_px if candidate else None),
            "confidence": _num(candidate.confidence if candidate else None),
            "world_x": _num(grasp.point[0] if grasp else None), "world_y": _num(grasp.point[1] if grasp else None),
            "world_z": _num(grasp.point[2] if grasp else None), "world_yaw": _num(grasp.yaw if grasp else None),
            "opening_m": _num(grasp.opening if grasp else None), "depth_m": _num(grasp.depth if grasp else None),
            "outcome": "success" if success else result.outcome,
            "failure_type": "" if success else result.outcome,
            "counted": verdict.counted, "credited": credited or "",
            "judged": (attempt.judged or "") if attempt else "",
            "held_after_lift": ";".join(f"{name}:{'+'.join(parts)}"
                                        for name, parts in attempt.held_after_lift.items()) if attempt else "",
            "transported": ";".join(attempt.transported) if attempt else "",
            "replaced": ";".join(verdict.replaced), "retired": ";".join(verdict.retired),
            "privileged": self.policy.needs_ground_truth,
            "rehearsals": result.rehearsals,
            "detail": detail,
            "sim_seconds": _num(attempt.sim_seconds if attempt else 0.0),
            "planning_seconds": _num(result.planning_seconds),
            "wall_seconds": _num(attempt.wall_seconds if attempt else 0.0),
        }


def _num(value: float | None) -> str:
    return "" if value is None else f"{float(value):.6g}"


POLICY_THREADS = 1
"""Torch threads a learned policy plans with, whatever the number of workers or cores: a network's
near-tied outputs follow the threads' split of its arithmetic, and with two threads AFFGA-Net took other
grasps than with one (the main job's unknown pile: 142 steps against 127)."""


def run_set(spec: SetSpec, out: Path, on_row: Callable[[dict], None] | None = None, snapshots: str = "none") -> Path:
    """Run (or resume) one set; returns its rows file."""
    import sys

    from harness.allocator import keep_freed_memory
    from policies.registry import make_policy

    def policy():
        made = make_policy(spec.policy, **dict(spec.policy_options))
        if "torch" in sys.modules:  # a learned policy has loaded it
            sys.modules["torch"].set_num_threads(POLICY_THREADS)
        return made

    keep_freed_memory()
    runner = SetRunner(spec, out, policy, on_row, snapshots)
    runner.run()
    return runner.rows_path


def check_output_folder(out: Path, resume: bool) -> None:
    """Refuse to overwrite results and fail early on a folder that cannot be written."""
    if out.exists() and any(out.iterdir()) and not resume:
        raise HarnessError(f"{out} already holds results; pass --resume to continue that run, or choose another --out")
    try:
        (out / "sets").mkdir(parents=True, exist_ok=True)
        probe = out / ".write-test"
        probe.write_bytes(b"x" * 65536)
        probe.unlink()
    except OSError as exc:
        raise HarnessError(f"cannot write results to {out}: {exc.strerror or exc}") from exc
