"""One physical grasp attempt: open, approach, descend, close, lift, carry, release, judge.

Physics decides the outcome. The hand moves by servo targets that advance at limited
speeds inside MuJoCo (no teleporting through objects, no Python per physics step); only in
free space, just above whatever lies under the hand before the descent and after the
release, is the hand placed directly. Each phase has a time cap. Time is simulated where
the judgement needs it: the descent, the close and the lift at careful speeds, the carry and
the lowering over the receptacle at a robot's usual speeds, and no retreat: once the fingers
have opened, the hand leaves and only the objects are left to come to rest.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import mujoco
import numpy as np

from harness.contract import SceneError, WorldGrasp
from harness.sim.scene import Scene


# Not StrEnum: that would change str(Outcome.X) from 'Outcome.X' to its value.
class Outcome(str, Enum):  # noqa: UP042
    SUCCESS = "success"
    BLOCKED = "blocked"
    """The hand hit another object or the bin before reaching grasp depth."""
    PUSHED = "pushed"
    """The target moved away during approach or closing and was not held."""
    DROPPED = "dropped"
    """Held after closing, lost during lift or transport."""
    EMPTY = "empty"
    """Closed on nothing."""
    MULTIPLE = "multiple"
    """More than one object came to rest in the receptacle."""
    UNHELD = "unheld"
    """An object reached the receptacle without being held between opposing jaws (carried on a
    knuckle, balanced on a finger, or held by fingers 2 and 3 alone, which are one jaw)."""
    WRONG_OBJECT = "wrong_object"
    """A grasp on the target transported another object instead (paper A: success is the grasp
    transporting *the target object* to the receptacle)."""
    INVALID = "invalid"
    """Physics warnings or divergence: the attempt does not count and the scene is rebuilt."""


@dataclass(frozen=True)
class ExecutionConfig:
    """Speeds, heights and time caps of the motion; every phase is bounded."""

    control_dt: float = 0.01
    """Interval of the checks while the hand can touch things (contacts, stall, arrival); free
    motions run as one stretch of physics."""
    approach_margin: float = 0.02
    """The descent starts with the pads this far above the highest thing within :attr:`hand_radius`."""
    hand_radius: float = 0.10
    """Reach of the hand around the TCP in plan view, fingers open (the parallel jaw's frozen finger included)."""
    descend_speed: float = 0.15
    carry_clearance: float = 0.04
    """The lift raises what the hand holds this far above the taller of the bin's and the receptacle's
    walls (and the TCP at least to :attr:`release_height`) before the carry."""
    lift_speed: float = 0.25
    carry_speed: float = 1.0
    lower_speed: float = 0.5
    release_height: float = 0.13
    """TCP height when the fingers open over the receptacle: a short drop that does not bounce out."""
    turn_speed: float = 3.0
    depth_tolerance: float = 0.012
    close_timeout: float = 1.5
    stall_speed: float = 0.05
    stall_time: float = 0.1
    release_time: float = 0.25
    """Long enough for the fingers to open and let go; the hand then leaves and the object falls on its own."""
    rest_timeout: float = 2.0
    moved_threshold: float = 0.02
    """A target that moved more than this before being held was pushed."""
    phase_slack: float = 1.0
    """Seconds a motion may take beyond its distance / speed before it is capped."""
    holding_phases: tuple[str, ...] = ("lift", "hold", "carry", "lower")
    """Phases in which the hand holds what it grasped: only they run noslip. Through the descent and
    the close as well it made those steps 2-3 times as dear, and the same attempts' outcomes agree in
    97.8 % with and without it there (``harness bench --parts fidelity``)."""
    contact_phases: tuple[str, ...] = ("descend", "close")
    """Phases in which the hand can touch things: checked every :attr:`control_dt` and their hand contacts
    recorded (what a blocked or pushed attempt touched); every other phase runs as one stretch of physics."""


@dataclass
class AttemptRecord:
    outcome: Outcome
    target: str | None
    """The object under the grasp point in the image at planning time (from the segmentation)."""
    transported: list[str] = field(default_factory=list)
    """Objects at rest in the receptacle after the attempt."""
    held_after_close: list[str] = field(default_factory=list)
    held_after_lift: dict[str, list[str]] = field(default_factory=dict)
    """Objects held between opposing jaws at the end of the lift: name -> what of the fingers touches
    it (``pad 1``, ``link 2``: a pad, or a finger's link in an enveloping grasp)."""
    held_at_receptacle: list[str] = field(default_factory=list)
    """Objects still held between opposing jaws when the hand has lowered over the receptacle."""
    judged: str | None = None
    """The object the outcome is about: the one at rest in the receptacle (success, unheld, wrong
    object), else the target."""
    moved: dict[str, tuple[list[float], list[float]]] = field(default_factory=dict)
    """Objects that moved more than 1 cm: name -> (start, end) position."""
    contacts: list[tuple[str, str, str]] = field(default_factory=list)
    """(phase, what the hand touched, the hand part that touched it: ``finger N`` or ``palm``) for
    each new contact of hand and world, in the phases :attr:`ExecutionConfig.contact_phases` names."""
    phase_seconds: dict[str, float] = field(default_factory=dict)
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    reached_depth: bool = True
    hold_slip_m: float | None = None
    """With a hold after the lift: how far the object moved relative to the TCP during it."""
    stopped_early: str = ""
    """A rehearsal's attempt stopped at the first sign of failure: the phase after which it stopped."""
    detail: str = ""


_INSTABILITY_WARNINGS = np.array([int(mujoco.mjtWarning.mjWARN_BADQACC), int(mujoco.mjtWarning.mjWARN_BADQPOS),
                                  int(mujoco.mjtWarning.mjWARN_BADQVEL)])


class PhysicsInvalid(Exception):
    pass


class _StoppedEarly(Exception):
    """A rehearsal saw its attempt fail: the rest need not be simulated."""


def held_between_jaws(pairs: np.ndarray, geom_object: np.ndarray, geom_finger: np.ndarray) -> dict[int, set[int]]:
    """Objects held between opposing jaws: object index -> the fingers that touch it.

    ``pairs`` are the contacts' geom pairs, ``geom_object`` maps a geom to its object (-1: not an
    object) and ``geom_finger`` a geom to the finger it belongs to (0: not a finger; a frozen
    finger that cannot squeeze is 0 too). Held means finger 1 (the d1 jaw) and finger 2 or 3 (the
    opposing jaw) both touch the object, with their pads or, in an enveloping grasp, with their
    proximal links: fingers 2 and 3 alone are one jaw pressing it against nothing, and the palm or
    a single finger holds nothing.
    """
    touches: dict[int, set[int]] = {}
    for finger_side in (0, 1):
        fingers, others = pairs[:, finger_side], pairs[:, 1 - finger_side]
        objects = geom_object[others]
        hit = (geom_finger[fingers] > 0) & (objects >= 0)
        for obj, finger in zip(objects[hit].tolist(), geom_finger[fingers[hit]].tolist(), strict=True):
            touches.setdefault(obj, set()).add(finger)
    return {index: fingers for index, fingers in touches.items() if 1 in fingers and fingers & {2, 3}}


class Executor:
    """Runs attempts on a scene that holds a gripper. ``on_tick`` (if set) sees every control tick."""

    def __init__(self, scene: Scene, config: ExecutionConfig = ExecutionConfig(),
                 on_tick: Callable[[str], None] | None = None) -> None:
        if scene.gripper is None:
            raise SceneError("the scene has no gripper: build it with one to execute grasps")
        self.scene, self.gripper, self.config, self.on_tick = scene, scene.gripper, config, on_tick
        self.substeps = max(1, round(config.control_dt / scene.model.opt.timestep))
        ngeom = scene.model.ngeom
        self._is_hand = np.zeros(ngeom, bool)
        self._is_hand[self.gripper.geom_ids] = True
        self._parts = ["palm", *sorted({p for p in self.gripper.geom_parts() if p != "palm"})]
        self._part_of = np.zeros(ngeom, int)
        """Index into ``_parts`` of each hand geom (0, the palm, for every other geom too)."""
        self._part_of[self.gripper.geom_ids] = [self._parts.index(p) for p in self.gripper.geom_parts()]
        active = {f"finger {f}": f for f in self.gripper.pad_fingers}
        finger_of_part = np.array([active.get(part, 0) for part in self._parts])
        self._geom_finger = finger_of_part[self._part_of]
        """The active finger each geom belongs to (0: not an active finger's, e.g. the palm or a frozen finger)."""
        self._geom_names: dict[int, str] = {}
        jaws = self.gripper.jaws()
        self._reach_below_tcp = max([jaws.reach_below_tcp, *(-float(np.nanmin(p.cells[..., 2])) for p in jaws.parts)])
        """How far the hand's lowest point (a pad, or a frozen finger) may hang below the TCP."""

    # ------------------------------------------------------------ low level

    def _run(self, phase: str, seconds: float, until: Callable[[], bool] | None = None) -> bool:
        """Step the physics for ``seconds`` with the servos as they are set; True if ``until`` came true.

        While the hand may touch things (:attr:`ExecutionConfig.contact_phases`), with an ``until``
        or a tick observer, it checks every control interval; otherwise the whole stretch is one
        ``mj_step`` call. Non-finite or runaway state shows as MuJoCo's own bad-qpos/qvel/qacc
        warnings, which ``mj_step`` raises (and counts across an automatic reset) in every step; they
        are read at the end of the run, which then fails the attempt.
        """
        steps = max(0, round(seconds / self.scene.model.opt.timestep))
        fine = until is not None or self.on_tick is not None or phase in self.config.contact_phases
        chunk = self.substeps if fine else max(1, steps)
        data = self.scene.data
        contacts = phase in self.config.contact_phases
        self.scene.noslip(phase in self.config.holding_phases)
        came_true = False
        while steps > 0 and not came_true:
            count = min(chunk, steps)
            self.scene.step(count)
            steps -= count
            if contacts and data.ncon:
                self._note_contacts(phase)
            if self.on_tick:
                self.on_tick(phase)
            came_true = until is not None and until()
        # Once per run of steps: a warning stays counted until the next attempt clears the counts.
        bad = _INSTABILITY_WARNINGS[data.warning.number[_INSTABILITY_WARNINGS] > 0]
        if bad.size:
            raise PhysicsInvalid(f"MuJoCo warning {mujoco.mjtWarning(int(bad[0])).name} during {phase}")
        return came_true

    def _note_contacts(self, phase: str) -> None:
        """Record each new (phase, thing the hand touched, hand part) triple."""
        pairs = self.scene.data.contact.geom
        hand = self._is_hand[pairs]
        mixed = hand[:, 0] != hand[:, 1]
        if not mixed.any():
            return
        pairs, hand = pairs[mixed], hand[mixed]
        others, parts = pairs[~hand], pairs[hand]  # per contact: the world's geom, the hand's geom
        parts = self._part_of[parts]
        seen = self._seen_geoms.get(phase)
        if seen is None:
            seen = self._seen_geoms[phase] = np.zeros((len(self._is_hand), len(self._parts)), bool)
        fresh = ~seen[others, parts]
        if not fresh.any():
            return
        seen[others[fresh], parts[fresh]] = True
        for other, part in sorted(set(zip(others[fresh].tolist(), parts[fresh].tolist(), strict=True))):
            entry = (phase, self._geom_label(other), self._parts[part])
            if entry not in self._seen:
                self._seen.add(entry)
                self.record.contacts.append(entry)

    def _geom_label(self, geom: int) -> str:
        if geom not in self._geom_names:
            index = self.scene.geom_object[geom]
            self._geom_names[geom] = (self.scene.objects[index].name if index >= 0
                                      else (self.scene.model.geom(geom).name or "furniture"))
        return self._geom_names[geom]

    def _fingers(self, opening: float | None) -> None:
        if opening is None:
            self.gripper.command_close(self.scene.data)
        else:
            self.gripper.command_opening(self.scene.data, opening)

    def _move(self, phase: str, goal: np.ndarray, speed: float, opening: float | None) -> bool:
        """Servo the wrist to ``goal`` (x, y, z, yaw) at limited speed; True if it got there.

        The servo targets run to the goal in a straight line at ``speed`` (and the yaw at the turn
        speed) inside MuJoCo; then the wrist has :attr:`ExecutionConfig.phase_slack` seconds to
        come within 3 mm of it. Blocked by what it hits, it stops short, and the caller reads where.
        """
        gripper, data, timestep = self.gripper, self.scene.data, self.scene.model.opt.timestep
        pose = np.array([*goal[:4], 0.0, 0.0])
        delta = pose - gripper.wrist_target(data)
        duration = max(float(np.linalg.norm(delta[:3])) / speed, abs(float(delta[3])) / self.config.turn_speed)
        steps = math.ceil(duration / timestep - 1e-9)
        self._fingers(opening)
        if steps:
            gripper.drive_wrist(data, delta / (steps * timestep))
            self._run(phase, steps * timestep)
        gripper.command_wrist(data, pose)

        def arrived() -> bool:
            return math.dist(data.qpos[gripper.wrist_qpos[:3]].tolist(), pose[:3].tolist()) < 0.003

        return arrived() or self._run(phase, self.config.phase_slack, until=arrived)

    def _hold_still(self, phase: str, pose: np.ndarray, seconds: float,
                    until: Callable[[], bool] | None = None) -> bool:
        """Hold the wrist at ``pose`` (x, y, z, yaw) with the fingers closing, ``seconds`` or until ``until``."""
        self.gripper.command_wrist(self.scene.data, np.array([*pose[:4], 0.0, 0.0]))
        self._fingers(None)
        return self._run(phase, seconds, until)

    def _hold(self, pose: np.ndarray, index: int) -> bool:
        """Hold still in the air; record how far the object crept relative to the TCP."""
        start = self.scene.object_position(index) - self.gripper.tcp(self.scene.data)
        self._hold_still("hold", pose, self.hold_seconds)
        end = self.scene.object_position(index) - self.gripper.tcp(self.scene.data)
        self.record.hold_slip_m = float(np.linalg.norm(end - start))
        return True

    def _touching(self, index: int) -> list[str]:
        """What of the active fingers touches an object: ``pad N`` or ``link N``."""
        pairs = self.scene.data.contact.geom
        hand = self._geom_finger[pairs] > 0
        on_object = self.scene.geom_object[pairs[:, ::-1]] == index
        geoms = pairs[hand & on_object]
        pads = set(self.gripper.pad_geoms.tolist())
        return sorted({f"{'pad' if g in pads else 'link'} {self._geom_finger[g]}" for g in geoms.tolist()})

    def _held(self) -> dict[int, set[int]]:
        return held_between_jaws(self.scene.data.contact.geom, self.scene.geom_object, self._geom_finger)

    def target_under(self, point: np.ndarray) -> int | None:
        """The object first hit by a ray cast straight down onto the grasp point."""
        geom = np.zeros(1, dtype=np.int32)
        origin = np.array([point[0], point[1], 1.0])
        # Furniture (group 0) and visual meshes (group 1): rays do not see vertex-only hull meshes.
        groups = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)
        distance = mujoco.mj_ray(self.scene.model, self.scene.data, origin, np.array([0.0, 0.0, -1.0]), groups, 1, -1,
                                 geom)
        if distance < 0:
            return None
        index = int(self.scene.geom_object[geom[0]])
        return index if index >= 0 else None

    # ------------------------------------------------------------ the attempt

    def attempt(self, grasp: WorldGrasp, hold_seconds: float = 0.0, target: int | None = None,
                require_target: bool = True, stop_early: bool = False) -> AttemptRecord:
        """Execute one grasp and judge it.

        ``target``: the object the grasp was planned on (the trial reads it from the segmentation at
        the grasp pixel); None casts a ray down onto the grasp point instead. With ``require_target``
        a grasp that transports another object is a ``wrong_object`` failure, not a success.
        ``hold_seconds`` > 0 holds still after the lift and measures slip. ``stop_early`` (rehearsals)
        ends the attempt at the first sure sign of failure: a blocked descent, or the object to
        transport not held between the jaws at the end of the lift or over the receptacle, both of which
        success requires (:meth:`_judge`). Success is only ever judged on a whole attempt, so a stopped
        attempt says success exactly where a whole one does.
        """
        self.hold_seconds, self.stop_early = hold_seconds, stop_early
        wall_start, sim_start = time.perf_counter(), self.scene.time
        if target is None:
            target = self.target_under(grasp.point)
        self.record = AttemptRecord(outcome=Outcome.EMPTY,
                                    target=self.scene.objects[target].name if target is not None else None)
        self._seen: set[tuple[str, str, str]] = set()
        self._seen_geoms: dict[str, np.ndarray] = {}
        start_positions = np.array([self.scene.object_position(i) for i in range(len(self.scene.objects))])
        self.scene.data.warning.number[:] = 0
        try:
            self._execute(grasp, target, start_positions, require_target)
        except PhysicsInvalid as exc:
            self.record.outcome, self.record.detail = Outcome.INVALID, str(exc)
        except _StoppedEarly:
            pass
        finally:
            self.gripper.park(self.scene.data)
            mujoco.mj_forward(self.scene.model, self.scene.data)
        end_positions = np.array([self.scene.object_position(i) for i in range(len(self.scene.objects))])
        for index, (a, b) in enumerate(zip(start_positions, end_positions, strict=True)):
            if np.linalg.norm(b - a) > 0.01:
                self.record.moved[self.scene.objects[index].name] = (a.round(4).tolist(), b.round(4).tolist())
        self.record.sim_seconds = self.scene.time - sim_start
        self.record.wall_seconds = time.perf_counter() - wall_start
        return self.record

    def _phase(self, name: str, run: Callable[[], bool]) -> bool:
        start = self.scene.time
        result = run()
        self.record.phase_seconds[name] = round(self.scene.time - start, 4)
        return result

    def _execute(self, grasp: WorldGrasp, target: int | None, start_positions: np.ndarray,
                 require_target: bool) -> None:
        config, gripper, scene, data = self.config, self.gripper, self.scene, self.scene.data
        names = [o.name for o in scene.objects]
        hand_yaw = float(grasp.yaw - gripper.jaw_axis_yaw)
        hand_yaw = (hand_yaw + np.pi) % (2 * np.pi) - np.pi
        rotation = np.array([[np.cos(hand_yaw), -np.sin(hand_yaw), 0],
                             [np.sin(hand_yaw), np.cos(hand_yaw), 0],
                             [0, 0, 1]])
        offset = rotation @ gripper.tcp_offset(grasp.opening)
        grasp_wrist = np.array([grasp.point[0], grasp.point[1], grasp.depth]) - offset
        # Free space down to just above whatever lies under the hand: it is placed there, pre-shaped.
        safe_tcp = (max(grasp.point[2], scene.top_near(grasp.point, config.hand_radius))
                    + self._reach_below_tcp + config.approach_margin)
        above = np.array([grasp_wrist[0], grasp_wrist[1], max(safe_tcp, grasp.depth) - offset[2], hand_yaw])
        gripper.set_wrist_pose(data, [*above[:3], hand_yaw, 0.0, 0.0])
        gripper.set_shape(data, grasp.opening)

        descend = np.array([*grasp_wrist, hand_yaw])
        self._phase("descend", lambda: self._move("descend", descend, config.descend_speed, grasp.opening))
        tcp_error = gripper.tcp(data)[2] - grasp.depth
        if tcp_error > config.depth_tolerance:
            self.record.reached_depth = False
            self.record.outcome = Outcome.BLOCKED
            hit = sorted({f"{what} with {part}" for phase, what, part in self.record.contacts if phase == "descend"})
            self.record.detail = (f"stopped {tcp_error * 1000:.0f} mm above grasp depth; "
                                  f"touched {', '.join(hit) or 'nothing'}")
            self._stop_if_early("descend", Outcome.BLOCKED, self.record.detail)
            # Straight up and away (not simulated); what the hand disturbed comes to rest before the
            # next observation, as after every attempt.
            gripper.park(data)
            self._phase("settle", lambda: scene.settle(max_seconds=config.rest_timeout))
            return

        closing_started = moving_at = scene.time

        def stalled() -> bool:
            nonlocal moving_at
            if gripper.finger_speed(data) > config.stall_speed:
                moving_at = scene.time
            return scene.time - moving_at > config.stall_time and scene.time - closing_started > 0.2

        hold = descend.copy()
        self._phase("close", lambda: self._hold_still("close", hold, config.close_timeout, until=stalled))
        held = self._held()
        self.record.held_after_close = [names[i] for i in sorted(held)]
        # Nothing between the jaws yet is no failure: the fingers close on while the hand lifts, and can
        # still take the object (a rehearsal stopped here had failed where the attempt succeeded).
        lift = np.array([*grasp_wrist[:2], self._carry_height(held, target) - offset[2], hand_yaw])
        self._phase("lift", lambda: self._move("lift", lift, config.lift_speed, None))
        lifted = self._held()
        self.record.held_after_lift = {names[i]: self._touching(i) for i in sorted(lifted)}
        if not held and not lifted:
            self._stop_if_early("lift", Outcome.PUSHED if self._moved(target, start_positions) else Outcome.EMPTY,
                                "nothing between the jaws after the close or the lift")
        self._stop_unless_carrying("lift", set(lifted), target, require_target, "at the end of the lift")
        if self.hold_seconds > 0 and lifted:
            self._phase("hold", lambda: self._hold(lift, min(lifted)))
        receptacle = scene.arena.receptacle_centre
        carry = np.array([receptacle[0] - offset[0], receptacle[1] - offset[1], lift[2], hand_yaw])
        self._phase("carry", lambda: self._move("carry", carry, config.carry_speed, None))
        lower = np.array([*carry[:2], config.release_height - offset[2], hand_yaw])
        self._phase("lower", lambda: self._move("lower", lower, config.lower_speed, None))
        in_hand = set(self._held())
        self.record.held_at_receptacle = [names[i] for i in sorted(in_hand)]
        self._stop_unless_carrying("lower", in_hand, target, require_target, "over the receptacle")

        def released() -> bool:
            gripper.command_opening(data, gripper.max_opening)
            return self._run("release", config.release_time)

        self._phase("release", released)
        # The fingers are open and the object has left them: the hand goes home (not simulated), and
        # the objects come to rest.
        gripper.park(data)
        self._phase("settle", lambda: scene.settle(max_seconds=config.rest_timeout))
        sunk = [names[i] for i in sorted(scene.active) if scene.object_position(i)[2] < -0.02]
        if sunk:  # below the table top: it went through the bin floor or the table, which solid bodies cannot
            raise PhysicsInvalid(f"{', '.join(sunk)} fell through the bin floor")
        self._judge(target, held, lifted, in_hand, self._moved(target, start_positions), require_target)

    def _carry_height(self, held: dict[int, set[int]], target: int | None) -> float:
        """TCP height at which what hangs from the hand (what it holds, else the target), however it swings
        about the grasp, clears the walls of the bin and the receptacle and every other object in play."""
        scene = self.scene
        hanging = sorted(held) or ([target] if target is not None else [])
        tcp = self.gripper.tcp(scene.data)
        below = max((scene.reach_from(i, tcp) for i in hanging), default=0.0)
        obstacles = max([scene.arena.bin_wall_height, scene.arena.receptacle_wall_height,
                         *(scene.highest_point(i) for i in scene.active if i not in hanging)])
        return max(self.config.release_height, obstacles + below + self.config.carry_clearance)

    def _moved(self, target: int | None, start_positions: np.ndarray) -> bool:
        return bool(target is not None and np.linalg.norm(
            self.scene.object_position(target)[:2] - start_positions[target][:2]) > self.config.moved_threshold)

    def _stop_if_early(self, phase: str, outcome: Outcome, detail: str) -> None:
        if self.stop_early:
            self.record.outcome, self.record.detail, self.record.stopped_early = outcome, detail, phase
            raise _StoppedEarly

    def _stop_unless_carrying(self, phase: str, held: set[int], target: int | None, require_target: bool,
                              when: str) -> None:
        """Stop a rehearsal whose hand no longer holds what a success needs it to carry."""
        wanted = {target} if require_target and target is not None else held
        if not held & wanted:
            names = [o.name for o in self.scene.objects]
            if held:
                self._stop_if_early(phase, Outcome.WRONG_OBJECT,
                                    f"holding {', '.join(names[i] for i in sorted(held))} {when}, not the target")
            self._stop_if_early(phase, Outcome.DROPPED, f"nothing held between the jaws {when}")

    def _judge(self, target: int | None, held: dict[int, set[int]], lifted: dict[int, set[int]], in_hand: set[int],
               moved_target: bool, require_target: bool) -> None:
        """Paper A: success is the grasp transporting the target object to the receptacle.

        Here that means: exactly one object at rest in the receptacle; held between opposing jaws
        at the end of the lift and still when the hand reached the receptacle; and (with
        ``require_target``) the object the grasp was planned on.
        """
        scene, record, names = self.scene, self.record, [o.name for o in self.scene.objects]
        speed, spin = scene.object_speeds()
        arrived = [i for i in range(len(names)) if scene.in_receptacle(i)
                   and speed[i] < scene.rest_speed and spin[i] < scene.rest_spin]
        moving = [names[i] for i in range(len(names)) if scene.in_receptacle(i) and i not in arrived]
        record.transported = [names[i] for i in arrived]
        if len(arrived) == 1:
            index = arrived[0]
            record.judged = names[index]
            if index not in lifted or index not in in_hand:
                record.outcome = Outcome.UNHELD
                when = "at the end of the lift" if index not in lifted else "when the hand reached the receptacle"
                record.detail = f"{names[index]} reached the receptacle but was not held between the jaws {when}"
            elif require_target and index != target:
                record.outcome = Outcome.WRONG_OBJECT
                record.detail = (f"planned on {names[target] if target is not None else 'no object'}, "
                                 f"transported {names[index]}")
            else:
                record.outcome = Outcome.SUCCESS
            return
        record.judged = names[target] if target is not None else None
        if len(arrived) > 1:
            record.outcome = Outcome.MULTIPLE
        elif held or lifted:
            record.outcome = Outcome.DROPPED
            record.detail = ("still moving in the receptacle when judged: " + ", ".join(moving) if moving
                             else "held after closing, lost before the receptacle" if not in_hand
                             else "not released in the receptacle")
        elif moved_target:
            record.outcome = Outcome.PUSHED
        else:
            record.outcome = Outcome.EMPTY
        if moving and record.outcome != Outcome.DROPPED:
            record.detail = "still moving in the receptacle when judged: " + ", ".join(moving)
