"""The protocol runner: replays the papers' trial rules, one set at a time, crash-safe.

A *set* (protocol, policy, gripper, object group, seed) is the unit of work. Each set
writes ``sets/<id>.csv``, one row flushed per attempt, and a checkpoint of everything
the next attempt depends on (counters, the random generator, the full MuJoCo state).
Every attempt starts from a state that went through that checkpoint, in an interrupted
run and an uninterrupted one alike, so ``--resume`` continues exactly where it stopped.
"""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from harness.contract import HarnessError, Policy, SceneError
from harness.seeding import DEPTH_NOISE, POLICY, stream
from harness.sim import assets
from harness.sim.camera import DepthNoise, OverheadCamera
from harness.sim.execution import Executor, Outcome
from harness.sim.grippers import make_gripper
from harness.sim.scene import Scene
from harness.trials.conversion import ConversionSettings
from harness.trials.protocols import Protocol
from harness.trials.trial import NO_GRASP, TrialResult, run_trial

COLUMNS = [
    "run_id", "set_id", "protocol", "policy", "gripper", "seed", "objects_per_scene", "group", "attempt", "round",
    "object", "target", "consecutive_failures", "grasp_u", "grasp_v", "grasp_theta", "grasp_width_px", "confidence",
    "world_x", "world_y", "world_z", "world_yaw", "opening_m", "depth_m", "outcome", "failure_type", "counted",
    "credited", "judged", "held_after_lift", "transported", "replaced", "retired", "privileged", "detail",
    "sim_seconds", "planning_seconds", "wall_seconds",
]
TIMING_COLUMNS = ("planning_seconds", "wall_seconds")
_STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION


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
        return f"{self.protocol.name}-{self.policy}-{self.gripper}-{self.group}-m{self.protocol.objects_per_scene}-s{self.seed}"


@dataclass
class _Counters:
    attempt: int = 0
    round: int = 0
    consecutive: int = 0
    successes: dict[str, int] = field(default_factory=dict)
    attempts_of: dict[str, int] = field(default_factory=dict)
    queue: list[int] = field(default_factory=list)
    """Objects waiting to enter the workspace (quota) or to be tried (attempts)."""
    done: bool = False


def _atomic_write(path: Path, data: bytes) -> None:
    handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
        object_set = assets.load_object_set(spec.group)
        self.rng = stream("evaluation", spec.seed)
        self.settings = ConversionSettings(jaw_clearance_m=self.protocol.jaw_clearance_m)
        used = self.protocol.objects_used or len(object_set.objects)
        if used > len(object_set.objects):
            raise HarnessError(f"protocol {self.protocol.name!r} uses {used} objects but set {spec.group!r} has "
                               f"{len(object_set.objects)}")
        chosen = sorted(int(i) for i in self.rng.permutation(len(object_set.objects))[:used])
        self.specs = [object_set.objects[i] for i in chosen]
        self.scene = Scene([assets.load_object(s) for s in self.specs], gripper=make_gripper(spec.gripper))
        self.scene.active = set()
        for index in range(len(self.specs)):
            self.scene.park(index)
        self.camera = OverheadCamera(self.scene, DepthNoise() if self.protocol.depth_noise else None)
        self.executor = Executor(self.scene)
        self.names = [s.name for s in self.specs]
        self.counters = _Counters()
        self._state = np.empty(mujoco.mj_stateSize(self.scene.model, _STATE_SPEC))

    # ------------------------------------------------------------ checkpoint

    def _checkpoint(self, pending_row: dict | None) -> None:
        """Pass the state through what a checkpoint keeps, so an uninterrupted run continues exactly
        as a resumed one does, and write the checkpoint (with the row about to be appended)."""
        mujoco.mj_getState(self.scene.model, self.scene.data, self._state, _STATE_SPEC)
        self._restore(self._state)
        meta = {"counters": self.counters.__dict__, "rng": self.rng.bit_generator.state,
                "active": sorted(self.scene.active), "pending_row": pending_row}
        buffer = io.BytesIO()
        np.savez(buffer, physics=self._state, meta=np.array(json.dumps(meta, default=int)))
        _atomic_write(self.state_path, buffer.getvalue())

    def _restore(self, state: np.ndarray) -> None:
        """A fresh ``MjData`` holding ``state``, poses up to date. (Sleeping is not part of the state,
        so every object starts the next attempt awake, resumed or not.)"""
        mujoco.mj_resetData(self.scene.model, self.scene.data)
        mujoco.mj_setState(self.scene.model, self.scene.data, state, _STATE_SPEC)
        self.scene.update_positions()

    def _load(self) -> bool:
        if not self.state_path.exists():
            return False
        with np.load(self.state_path) as data:
            meta = json.loads(str(data["meta"]))
            self._restore(data["physics"])
        counters = meta["counters"]
        self.counters = _Counters(**counters)
        self.rng.bit_generator.state = meta["rng"]
        self.scene.active = set(meta["active"])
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
        new = not self.rows_path.exists()
        with self.rows_path.open("a", newline="") as stream:
            writer = csv.DictWriter(stream, fieldnames=COLUMNS)
            if new:
                writer.writeheader()
            writer.writerow(row)
            stream.flush()
            os.fsync(stream.fileno())
        if self.on_row:
            self.on_row(row)

    # ------------------------------------------------------------ the set

    def run(self) -> None:
        self.rows_path.parent.mkdir(parents=True, exist_ok=True)
        if not self._load():
            self._start()
            self._checkpoint(None)
        while not self.counters.done:
            row = self._one_attempt()
            self._checkpoint(row)
            self._append(row)
        self.camera.close()

    def _drop(self, indices: list[int]) -> None:
        try:
            self.scene.drop(self.rng, indices)
        except SceneError:
            # Objects that keep leaving the bin are placed one by one at the centre as a last resort.
            for index in indices:
                self.scene.drop(self.rng, [index], max_redrops=6)

    def _start(self) -> None:
        protocol, counters = self.protocol, self.counters
        order = [int(i) for i in self.rng.permutation(len(self.specs))]
        counters.successes = {n: 0 for n in self.names}
        counters.attempts_of = {n: 0 for n in self.names}
        if protocol.kind == "clear":
            counters.queue = order
            self._new_round()
        else:
            counters.queue = order
            self._fill()

    def _fill(self) -> None:
        """Bring objects from the queue into the workspace until it holds M (quota) or one (attempts)."""
        counters = self.counters
        limit = self.protocol.objects_per_scene
        entering = []
        while counters.queue and len(self.scene.active) + len(entering) < limit:
            entering.append(counters.queue.pop(0))
        if entering:
            self._drop(entering)
        if not self.scene.active:
            counters.done = True

    def _new_round(self) -> None:
        counters, protocol = self.counters, self.protocol
        for index in list(self.scene.active):
            self.scene.remove(index)
        if counters.round >= protocol.rounds:
            counters.done = True
            return
        chosen = [int(i) for i in self.rng.choice(len(self.specs), size=min(protocol.objects_per_scene, len(self.specs)),
                                                   replace=False)]
        counters.round += 1
        counters.consecutive = 0
        if protocol.placement == "packed":
            self._place_upright(chosen)
        else:
            self._drop(chosen)

    def _place_upright(self, indices: list[int]) -> None:
        """Packed scenes: objects set down upright at random non-overlapping spots, then settled."""
        placed: list[tuple[np.ndarray, float]] = []
        half = self.scene.arena.bin_inner / 2
        for index in indices:
            radius = float(np.linalg.norm(self.scene.objects[index].extents[:2]) / 2)
            for _ in range(200):
                xy = self.rng.uniform(-half + radius + 0.02, half - radius - 0.02, 2)
                if all(np.linalg.norm(xy - other) > radius + r + 0.005 for other, r in placed):
                    break
            placed.append((xy, radius))
            height = self.scene.objects[index].extents[2] / 2
            yaw = self.rng.uniform(0, 2 * np.pi)
            self.scene.set_object_pose(index, [xy[0], xy[1], self.scene.arena.floor_z + height + 0.002],
                                       [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
            self.scene.active.add(index)
        self.scene.settle()

    def _depth_rng(self) -> np.random.Generator:
        """The depth noise of the coming step: a function of the set's seed and the step alone, so a
        resumed run draws the same noise without checkpointing a generator."""
        return stream(DEPTH_NOISE, self.spec.seed, self.counters.attempt)

    def _credit(self, result: TrialResult) -> str | None:
        """The object the attempt is credited with: the success's, or, for several objects in one
        grasp, one at random of those that came to rest in the receptacle."""
        attempt = result.attempt
        if attempt is None:
            return None
        if result.outcome == Outcome.SUCCESS.value:
            return attempt.transported[0]
        if result.outcome == Outcome.MULTIPLE.value and self.protocol.multiple_counts_as_success:
            return str(self.rng.choice(sorted(attempt.transported))) if attempt.transported else None
        return None

    def _one_attempt(self) -> dict:
        protocol, counters, scene = self.protocol, self.counters, self.scene
        active_at_start = set(scene.active)
        if protocol.kind == "attempts":
            # Paper B: every trial of an object starts from a fresh random pose.
            self._drop(sorted(scene.active))
        target = next(iter(scene.active)) if len(scene.active) == 1 else None
        self.policy.reset(stream(POLICY, self.spec.seed, self.counters.attempt))
        result = run_trial(self.executor, self.camera, self.policy, target=target,
                           confidence_threshold=protocol.confidence_threshold, settings=self.settings,
                           timeout_s=protocol.policy_timeout_s, rgb=True if self.snapshots != "none" else None,
                           require_target=protocol.require_target, depth_rng=self._depth_rng())
        counters.attempt += 1
        credited = self._credit(result)
        replaced: list[str] = []
        counted = result.outcome != Outcome.INVALID.value
        before = counters.consecutive
        in_receptacle = [i for i in sorted(scene.active) if scene.in_receptacle(i)]

        if result.outcome == Outcome.INVALID.value:
            # The attempt does not count; the scene is rebuilt from scratch.
            for index in range(len(self.specs)):
                scene.park(index)
            self._drop(sorted(scene.active))
            replaced = [self.names[i] for i in sorted(scene.active)]
        elif credited is not None:
            counters.consecutive = 0
            counters.successes[credited] += 1
            index = self.names.index(credited)
            others = [i for i in in_receptacle if i != index]
            if protocol.kind == "attempts":
                pass  # the object stays; the next trial drops it afresh
            else:
                scene.remove(index)
                for i in others:
                    scene.remove(i)
                back = others if protocol.kind == "quota" else []
                if protocol.kind == "quota" and counters.successes[credited] < protocol.successes_per_object:
                    back.append(index)
                if back:
                    self._drop(back)
                    replaced = [self.names[i] for i in back]
        else:
            counters.consecutive += 1
            for index in in_receptacle:  # transported but not credited: back into the bin
                scene.remove(index)
                if protocol.kind != "clear":
                    self._drop([index])
            strays = [i for i in sorted(scene.active) if not scene.in_bin(i)]
            if strays:
                if protocol.kind == "clear":
                    for index in strays:
                        scene.remove(index)
                else:
                    self._drop(strays)
                    replaced += [self.names[i] for i in strays]
            if protocol.kind == "quota" and counters.consecutive >= protocol.max_consecutive_failures:
                self._drop(sorted(scene.active))
                replaced = [self.names[i] for i in sorted(scene.active)]
                counters.consecutive = 0

        focus = credited or (result.attempt.target if result.attempt else None)
        if focus is None and target is not None:
            focus = self.names[target]
        if focus in counters.attempts_of and counted:
            counters.attempts_of[focus] += 1
        self._advance(result, focus)
        retired = sorted(self.names[i] for i in active_at_start - scene.active)
        self._snapshot(result, credited is not None)
        return self._row(result, credited, focus, before, counted, replaced, retired)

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

    def _advance(self, result: TrialResult, focus: str | None) -> None:
        """Retire objects at quota, bring in the next ones, end rounds and sets."""
        protocol, counters, scene = self.protocol, self.counters, self.scene
        if protocol.kind == "quota":
            for index in sorted(scene.active):
                name = self.names[index]
                if (counters.attempts_of[name] >= protocol.max_attempts_per_object
                        and counters.successes[name] < protocol.successes_per_object):
                    scene.remove(index)
            self._fill()
        elif protocol.kind == "attempts":
            current = next(iter(scene.active), None)
            if current is not None and counters.attempts_of[self.names[current]] >= protocol.attempts_per_object:
                scene.remove(current)
            self._fill()
        else:
            ended = (not scene.active or result.outcome == NO_GRASP
                     or counters.consecutive >= protocol.max_consecutive_failures)
            if ended:
                self._new_round()
        if counters.attempt >= protocol.max_attempts:
            counters.done = True

    def _row(self, result: TrialResult, credited: str | None, focus: str | None, consecutive: int, counted: bool,
             replaced: list[str], retired: list[str]) -> dict:
        spec, candidate = self.spec, result.candidate
        grasp = result.conversion.grasp if result.conversion and result.conversion.grasp else None
        attempt = result.attempt
        success = credited is not None
        return {
            "run_id": spec.run_id, "set_id": spec.set_id, "protocol": self.protocol.name, "policy": spec.policy,
            "gripper": spec.gripper, "seed": spec.seed, "objects_per_scene": self.protocol.objects_per_scene,
            "group": spec.group, "attempt": self.counters.attempt, "round": self.counters.round,
            "object": focus or "", "target": result.target or "", "consecutive_failures": consecutive,
            "grasp_u": _num(candidate.u if candidate else None), "grasp_v": _num(candidate.v if candidate else None),
            "grasp_theta": _num(candidate.theta if candidate else None),
            "grasp_width_px": _num(candidate.width_px if candidate else None),
            "confidence": _num(candidate.confidence if candidate else None),
            "world_x": _num(grasp.point[0] if grasp else None), "world_y": _num(grasp.point[1] if grasp else None),
            "world_z": _num(grasp.point[2] if grasp else None), "world_yaw": _num(grasp.yaw if grasp else None),
            "opening_m": _num(grasp.opening if grasp else None), "depth_m": _num(grasp.depth if grasp else None),
            "outcome": "success" if success else result.outcome,
            "failure_type": "" if success else result.outcome,
            "counted": counted, "credited": credited or "",
            "judged": (attempt.judged or "") if attempt else "",
            "held_after_lift": ";".join(f"{name}:{'+'.join(parts)}"
                                        for name, parts in attempt.held_after_lift.items()) if attempt else "",
            "transported": ";".join(attempt.transported) if attempt else "",
            "replaced": ";".join(replaced), "retired": ";".join(retired),
            "privileged": self.policy.needs_ground_truth,
            "detail": "; ".join(text for text in (result.detail, "" if success or not result.rejections
                                                  else "refused first: " + "; ".join(result.rejections[:2])) if text)[:300],
            "sim_seconds": _num(attempt.sim_seconds if attempt else 0.0),
            "planning_seconds": _num(result.planning_seconds),
            "wall_seconds": _num(attempt.wall_seconds if attempt else 0.0),
        }


def _num(value: float | None) -> str:
    return "" if value is None else f"{float(value):.6g}"


def run_set(spec: SetSpec, out: Path, on_row: Callable[[dict], None] | None = None, snapshots: str = "none",
            threads: int | None = None) -> Path:
    """Run (or resume) one set; returns its rows file. ``threads``: torch threads for a learned policy
    (workers sharing a machine each take their share of the cores instead of all of them)."""
    import sys

    from harness.allocator import keep_freed_memory
    from policies.registry import make_policy

    keep_freed_memory()
    runner = SetRunner(spec, out, lambda: make_policy(spec.policy, **dict(spec.policy_options)), on_row, snapshots)
    if threads and "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(threads)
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
