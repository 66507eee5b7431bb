"""Procedural bin scenes: a table, a bin at its centre, a receptacle beside it, objects dropped in.

:class:`Scene` is the one owner of simulation state (the compiled model and its data);
everything else (camera, grippers, protocols) reads or changes the world through it.
Every random choice takes a ``numpy.random.Generator`` made from the set's seed, so the
same seed gives the same poses (seed 0 is a seed like any other).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from dm_control import mjcf

from harness.contract import CameraIntrinsics, GroundTruth, ObjectSetError, SceneError
from harness.sim import assets as asset_lib
from harness.sim.physics import DEFAULT_PHYSICS, PhysicsOptions

if TYPE_CHECKING:
    from harness.sim.grippers import Gripper

CAMERA_NAME = "overhead"
SIDE_CAMERA_NAME = "side"
"""For videos of attempts only; policies see the overhead camera."""
SHELF_ORIGIN = (3.0, -1.5)
"""Where objects wait while they are not in the scene: a floor far from the bin, one spot each."""
SHELF_COLUMNS = 10
SHELF_PITCH = 0.35
SIDE_CAMERA_POS = (0.95, -0.35, 0.65)
SIDE_CAMERA_TARGET = (0.0, 0.15, 0.08)


@dataclass(frozen=True)
class ArenaConfig:
    """Sizes of the fixed furniture, in metres; the table top is at z = 0."""

    bin_inner: float = 0.50
    bin_wall_height: float = 0.08
    wall_thickness: float = 0.02
    floor_thickness: float = 0.02
    """Thick plates: a light object that hits a thin plate fast can be pushed through it."""
    receptacle_centre: tuple[float, float] = (0.0, 0.50)
    receptacle_inner: float = 0.24
    receptacle_wall_height: float = 0.10
    drop_radius: float = 0.10
    """Objects are released above a random point of this disc around the bin centre."""
    wall_clearance: float = 0.03
    """Objects that settle closer than this to a bin wall are re-dropped (best effort): the papers'
    objects lay on an open platform, where no wall stands beside them."""
    camera_height: float = 0.85
    """Above the table; at 615 px focal length the 640 x 480 view covers 0.86 x 0.64 m of the bin floor,
    the whole bin but not the receptacle."""

    @property
    def floor_z(self) -> float:
        return self.floor_thickness


def _open_box(body: mjcf.Element, prefix: str, inner: float, height: float, config: ArenaConfig, rgba) -> None:
    """A square floor plate and four walls, as box geoms under ``body``."""
    half, t = inner / 2, config.wall_thickness / 2
    body.add("geom", name=f"{prefix}_floor", type="box", size=[half + 2 * t, half + 2 * t, config.floor_thickness / 2],
             pos=[0, 0, config.floor_thickness / 2], rgba=rgba)
    for index, (x, y, sx, sy) in enumerate([(half + t, 0, t, half + 2 * t), (-half - t, 0, t, half + 2 * t),
                                            (0, half + t, half, t), (0, -half - t, half, t)]):
        body.add("geom", name=f"{prefix}_wall{index}", type="box", size=[sx, sy, height / 2],
                 pos=[x, y, height / 2], rgba=rgba)


def build_arena(config: ArenaConfig, camera: CameraIntrinsics, options: PhysicsOptions) -> mjcf.RootElement:
    """The fixed world: table, bin, receptacle, lights and the overhead camera."""
    root = mjcf.RootElement(model="grasp_arena")
    options.apply(root)
    getattr(root.visual, "global").offwidth = max(camera.width, 640)
    getattr(root.visual, "global").offheight = max(camera.height, 480)
    root.visual.quality.shadowsize = 0
    root.visual.quality.offsamples = 0
    root.visual.headlight.ambient = [0.45, 0.45, 0.45]
    root.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    root.visual.map.znear = 0.01
    root.size.memory = "128M"
    root.worldbody.add("light", name="top", pos=[0, 0, 1.5], dir=[0, 0, -1], directional=True, castshadow=False,
                       diffuse=[0.5, 0.5, 0.5])
    root.worldbody.add("geom", name="table", type="box", size=[0.8, 0.8, 0.02], pos=[0, 0, -0.02],
                       rgba=[0.55, 0.42, 0.30, 1])
    root.worldbody.add("geom", name="shelf", type="box", size=[SHELF_COLUMNS * SHELF_PITCH / 2 + 0.2, 2.0, 0.02],
                       pos=[SHELF_ORIGIN[0] + SHELF_COLUMNS * SHELF_PITCH / 2, SHELF_ORIGIN[1] + 1.8, -0.02],
                       rgba=[0.3, 0.3, 0.3, 1])
    bin_body = root.worldbody.add("body", name="bin")
    _open_box(bin_body, "bin", config.bin_inner, config.bin_wall_height, config, [0.62, 0.64, 0.66, 1])
    receptacle = root.worldbody.add("body", name="receptacle", pos=[*config.receptacle_centre, 0])
    _open_box(receptacle, "receptacle", config.receptacle_inner, config.receptacle_wall_height, config,
              [0.25, 0.45, 0.75, 1])
    root.worldbody.add("camera", name=CAMERA_NAME, pos=[0, 0, config.camera_height], xyaxes=[1, 0, 0, 0, 1, 0],
                       fovy=camera.fovy_degrees)
    root.worldbody.add("camera", name=SIDE_CAMERA_NAME, pos=SIDE_CAMERA_POS,
                       xyaxes=_look_at_axes(SIDE_CAMERA_POS, SIDE_CAMERA_TARGET), fovy=50)
    return root


def _look_at_axes(eye: Sequence[float], target: Sequence[float]) -> list[float]:
    """MuJoCo camera ``xyaxes`` looking from ``eye`` at ``target`` with world z up."""
    forward = np.asarray(target, float) - np.asarray(eye, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return [*right, *np.cross(right, forward)]


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random unit quaternion (w, x, y, z) (Shoemake's method)."""
    u1, u2, u3 = rng.random(3)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.array([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2), b * np.sin(2 * np.pi * u3),
                     b * np.cos(2 * np.pi * u3)])[[3, 0, 1, 2]]


@dataclass(frozen=True)
class ObjectState:
    name: str
    position: np.ndarray
    quaternion: np.ndarray
    in_bin: bool


class Scene:
    """A compiled bin scene with its objects; the only holder of MjModel and MjData.

    A ``gripper``, if given, is added to the model and waits at its home pose.
    """

    rest_speed = 0.01
    """An object slower than this (m/s) and turning slower than :attr:`rest_spin` (rad/s) is at rest."""
    rest_spin = 0.3

    def __init__(
        self,
        objects: Sequence[asset_lib.ObjectAsset],
        arena: ArenaConfig = ArenaConfig(),
        camera: CameraIntrinsics = CameraIntrinsics(),
        options: PhysicsOptions = DEFAULT_PHYSICS,
        gripper: Gripper | None = None,
    ) -> None:
        self.arena, self.camera_intrinsics, self.options = arena, camera, options
        self.gripper = gripper
        self.objects = list(objects)
        self.physics_seconds, self.physics_steps = 0.0, 0
        """Wall seconds spent inside ``mj_step`` and steps taken (for the speed benchmark)."""
        self.mjcf_root = build_arena(arena, camera, options)
        frames = []
        for asset in self.objects:
            frame = self.mjcf_root.attach(asset_lib.object_model(asset, options))
            frame.add("freejoint")
            frames.append(frame)
        if gripper is not None:
            gripper.attach(self.mjcf_root)
        try:
            self.model = mujoco.MjModel.from_xml_string(self.mjcf_root.to_xml_string(), self.mjcf_root.get_assets())
        except ValueError as exc:
            raise SceneError(f"the scene did not compile: {exc}") from exc
        options.configure(self.model)
        self.data = mujoco.MjData(self.model)
        self.body_ids = np.array([self.model.body(frame.full_identifier).id for frame in frames], dtype=int)
        joints = [self.model.body_jntadr[b] for b in self.body_ids]
        self.qpos_adr = np.array([self.model.jnt_qposadr[j] for j in joints], dtype=int)
        self.dof_adr = np.array([self.model.jnt_dofadr[j] for j in joints], dtype=int)
        self.geom_object = np.full(self.model.ngeom, -1, dtype=int)
        """Object index of every geom (-1 for the arena and grippers)."""
        for index, body in enumerate(self.body_ids):
            self.geom_object[self.model.geom_bodyid == body] = index
        self.radii = np.array([float(np.linalg.norm(a.extents) / 2) for a in self.objects])
        self.active = set(range(len(self.objects)))
        """Objects in the workspace; the others wait on the shelf (see :meth:`park`)."""
        for index in range(len(self.objects)):
            self.park(index)
        if gripper is not None:
            gripper.bind(self.model)
            gripper.park(self.data)
        mujoco.mj_forward(self.model, self.data)

    # ------------------------------------------------------------ state

    @property
    def time(self) -> float:
        return float(self.data.time)

    STATE = mujoco.mjtState.mjSTATE_INTEGRATION
    """What :meth:`save_state` keeps besides sleep: everything the next step depends on (time,
    positions, velocities, controls and servo targets, the solver's warm start)."""

    def save_state(self) -> np.ndarray:
        """The state and which bodies sleep (MuJoCo's ``tree_asleep``, not part of any mjtState), in one vector."""
        state = np.empty(mujoco.mj_stateSize(self.model, self.STATE) + self.model.ntree)
        mujoco.mj_getState(self.model, self.data, state[:len(state) - self.model.ntree], self.STATE)
        state[len(state) - self.model.ntree:] = self.data.tree_asleep
        return state

    def restore_state(self, state: np.ndarray) -> None:
        """Go back to a saved state in a freshly reset ``MjData``, poses up to date, sleeping bodies asleep.

        Stepping on from a restored state is stepping on from the saved moment: the same positions to
        the last bit (tested), and the pile that slept then does not wake and cost solver time now.
        """
        size = mujoco.mj_stateSize(self.model, self.STATE)
        if state.shape != (size + self.model.ntree,):
            raise SceneError(f"a saved state of {state.size} numbers does not fit this scene "
                             f"({size + self.model.ntree}): it was saved from another scene or harness version")
        mujoco.mj_resetData(self.model, self.data)
        mujoco.mj_setState(self.model, self.data, state[:size], self.STATE)
        # Everything computed for every body first (the kinematics would wake the sleeping ones): a sleeping
        # body's mass matrix is not recomputed when a contact wakes it, so it must hold its real values.
        mujoco.mj_forward(self.model, self.data)
        self.data.tree_asleep[:] = state[size:].astype(int)
        self._update_sleep()

    def _update_sleep(self) -> None:
        """The arrays MuJoCo derives from ``tree_asleep`` (its ``mj_updateSleep``, which the bindings do not
        export): awake trees, bodies (static ones marked static, mocap ones awake) and degrees of freedom."""
        model, data = self.model, self.data
        awake = data.tree_asleep < 0
        data.tree_awake[:] = awake
        data.ntree_awake = int(awake.sum())
        tree = model.body_treeid
        asleep, awake_body, static = (int(mujoco.mjtSleepState.mjS_ASLEEP), int(mujoco.mjtSleepState.mjS_AWAKE),
                                      int(mujoco.mjtSleepState.mjS_STATIC))
        mocap = model.body_mocapid[model.body_rootid] >= 0
        body = np.where(tree < 0, np.where(mocap, awake_body, static),
                        np.where(awake[np.maximum(tree, 0)], awake_body, asleep))
        data.body_awake[:] = body
        bodies = np.nonzero(body != asleep)[0]
        data.body_awake_ind[:len(bodies)] = bodies
        data.nbody_awake = len(bodies)
        parents = np.nonzero((np.arange(model.nbody) > 0) & (body[model.body_parentid] != asleep))[0]
        data.parent_awake_ind[:len(parents)] = parents
        data.nparent_awake = len(parents)
        dofs = np.nonzero((tree[model.dof_bodyid] >= 0) & (body[model.dof_bodyid] == awake_body))[0]
        data.dof_awake_ind[:len(dofs)] = dofs
        data.nv_awake = len(dofs)

    def update_positions(self) -> None:
        """Bring body, geom and camera poses up to date with ``qpos`` (what rendering, ray casts and
        bin checks read) without the rest of ``mj_forward``; the next step computes everything."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def step(self, count: int = 1) -> None:
        start = time.perf_counter()
        mujoco.mj_step(self.model, self.data, nstep=count)
        self.physics_seconds += time.perf_counter() - start
        self.physics_steps += count

    def set_object_pose(self, index: int, position: Sequence[float] | np.ndarray,
                        quaternion: Sequence[float] | np.ndarray) -> None:
        """Put an object somewhere at rest. Its sleep countdown starts again, as when a body wakes: set
        down still, a body that was about to fall asleep would otherwise sleep where it is put, in mid-air
        (MuJoCo wakes a sleeping body that is moved, not an awake one that is nearly asleep)."""
        adr, dof = self.qpos_adr[index], self.dof_adr[index]
        self.data.qpos[adr:adr + 3] = position
        self.data.qpos[adr + 3:adr + 7] = np.asarray(quaternion) / np.linalg.norm(quaternion)
        self.data.qvel[dof:dof + 6] = 0.0
        tree = self.model.body_treeid[self.body_ids[index]]
        if self.data.tree_asleep[tree] < 0:
            self.data.tree_asleep[tree] = -(1 + mujoco.mjMINAWAKE)

    def remove(self, index: int) -> None:
        """Take an object out of the workspace (to the shelf)."""
        self.active.discard(index)
        self.park(index)

    def park(self, index: int) -> None:
        """Move an object out of the workspace to a spot of its own on the shelf, out of every view."""
        row, column = divmod(index, SHELF_COLUMNS)
        x = SHELF_ORIGIN[0] + SHELF_PITCH * column
        y = SHELF_ORIGIN[1] + SHELF_PITCH * row
        self.set_object_pose(index, [x, y, self.radii[index] + 0.01], [1.0, 0.0, 0.0, 0.0])

    def object_position(self, index: int) -> np.ndarray:
        return self.data.xpos[self.body_ids[index]].copy()

    def centre_of_mass(self, index: int) -> np.ndarray:
        return self.data.xipos[self.body_ids[index]].copy()

    def object_quaternion(self, index: int) -> np.ndarray:
        return self.data.xquat[self.body_ids[index]].copy()

    def object_rotation(self, index: int) -> np.ndarray:
        """World from the object's own frame, 3 x 3."""
        return self.data.xmat[self.body_ids[index]].reshape(3, 3).copy()

    def object_speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """Linear (m/s) and angular (rad/s) speed of every object."""
        velocity = self.data.qvel[self.dof_adr[:, None] + np.arange(6)]
        return np.linalg.norm(velocity[:, :3], axis=1), np.linalg.norm(velocity[:, 3:], axis=1)

    def in_bin(self, index: int) -> bool:
        """Inside the bin's walls (in plan view) and not below its floor."""
        x, y, z = self.object_position(index)
        half = self.arena.bin_inner / 2
        return bool(abs(x) < half and abs(y) < half and z > self.arena.floor_z - 0.01)

    def in_receptacle(self, index: int) -> bool:
        """Inside the receptacle's walls and below their tops."""
        x, y, z = self.object_position(index) - np.array([*self.arena.receptacle_centre, 0.0])
        half = self.arena.receptacle_inner / 2
        return bool(abs(x) < half and abs(y) < half and z < self.arena.receptacle_wall_height)

    def wall_gap(self, index: int) -> float:
        """Horizontal distance from the object's mesh to the nearest bin wall (negative if through it)."""
        rotation = self.data.xmat[self.body_ids[index]].reshape(3, 3)
        xy = (self.objects[index].visual_vertices @ rotation.T + self.data.xpos[self.body_ids[index]])[:, :2]
        return float(self.arena.bin_inner / 2 - np.abs(xy).max())

    def _world_hull_points(self, index: int) -> np.ndarray:
        if not hasattr(self, "_hull_points"):
            self._hull_points = [np.concatenate(o.hulls) for o in self.objects]
        body = self.body_ids[index]
        return self._hull_points[index] @ self.data.xmat[body].reshape(3, 3).T + self.data.xpos[body]

    def top_near(self, xy: Sequence[float] | np.ndarray, radius: float) -> float:
        """Highest point of the objects in play and the bin walls within ``radius`` (plan view) of ``xy``, world z."""
        x, y = float(xy[0]), float(xy[1])
        half = self.arena.bin_inner / 2
        top = self.arena.bin_wall_height if max(abs(x), abs(y)) > half - radius else self.arena.floor_z
        for index in self.active:
            position = self.data.xpos[self.body_ids[index]]
            if math.hypot(position[0] - x, position[1] - y) > radius + self.radii[index]:
                continue
            points = self._world_hull_points(index)
            near = np.hypot(points[:, 0] - x, points[:, 1] - y) <= radius
            if near.any():
                top = max(top, float(points[near, 2].max()))
        return top

    def reach_from(self, index: int, point: Sequence[float] | np.ndarray) -> float:
        """Distance from ``point`` to the object's farthest point: how far below it the object can hang,
        whichever way it swings about it."""
        return float(np.linalg.norm(self._world_hull_points(index) - np.asarray(point), axis=1).max())

    def highest_point(self, index: int) -> float:
        """World z of an object's highest point."""
        return float(self._world_hull_points(index)[:, 2].max())

    def states(self) -> list[ObjectState]:
        return [ObjectState(a.name, self.object_position(i), self.object_quaternion(i), self.in_bin(i))
                for i, a in enumerate(self.objects)]

    def ground_truth(self, target: int | None = None) -> GroundTruth:
        """Meshes and centres of mass of the objects in the workspace, world frame, for oracles and labels.

        ``target`` is an object index of this scene; in the result it indexes the listed objects.
        """
        indices = sorted(self.active)
        vertices, hulls = [], []
        for index in indices:
            rotation = self.data.xmat[self.body_ids[index]].reshape(3, 3)
            position = self.data.xpos[self.body_ids[index]]
            vertices.append(self.objects[index].visual_vertices @ rotation.T + position)
            hulls.append(np.concatenate(self.objects[index].hulls) @ rotation.T + position)
        return GroundTruth(tuple(self.objects[i].name for i in indices), tuple(vertices), tuple(hulls),
                           self.data.xipos[self.body_ids[indices]].copy(), self.arena.floor_z,
                           indices.index(target) if target in indices else None,
                           rotations=self.data.xmat[self.body_ids[indices]].reshape(-1, 3, 3).copy())

    # ------------------------------------------------------------ dropping

    def drop(self, rng: np.random.Generator, indices: Sequence[int] | None = None, max_redrops: int = 3) -> float:
        """Drop objects above the bin centre at random poses and settle; re-drop any that leave.

        Returns the simulated seconds it took. Raises :class:`SceneError` if objects keep
        leaving the bin.
        """
        pending = sorted(self.active if indices is None else indices)
        self.active |= set(pending)
        start = self.time
        for attempt in range(max_redrops + 1):
            self._place_in_column(pending, rng)
            settled = self.settle()
            active = sorted(self.active)
            pending = [i for i in active if not self.in_bin(i)]
            if not settled:
                speed, spin = self.object_speeds()
                moving = {i for i in active if speed[i] > 0.01 or spin[i] > 0.3}
                pending = sorted(set(pending) | moving)
            if not pending and attempt < max_redrops:
                pending = [i for i in active if self.wall_gap(i) < self.arena.wall_clearance]
            if not pending:
                return self.time - start
        names = ", ".join(self.objects[i].name for i in pending)
        raise SceneError(f"{names} left the bin or kept moving {max_redrops + 1} drops in a row; "
                         "use fewer or smaller objects")

    def _place_in_column(self, indices: Sequence[int], rng: np.random.Generator) -> None:
        """Stack the objects' bounding spheres above the bin centre, each with a random pose."""
        z = self.arena.floor_z + 0.02 + max(
            (self.object_position(i)[2] + self.radii[i] for i in self.active if i not in indices),
            default=0.0,
        )
        for index in indices:
            z += self.radii[index]
            radius, angle = self.arena.drop_radius * np.sqrt(rng.random()), 2 * np.pi * rng.random()
            self.set_object_pose(index, [radius * np.cos(angle), radius * np.sin(angle), z], random_quaternion(rng))
            z += self.radii[index] + 0.005
        mujoco.mj_forward(self.model, self.data)

    def settle(self, max_seconds: float = 5.0, linear: float = rest_speed, angular: float = rest_spin) -> bool:
        """Step until every object in play is at rest (two checks 50 ms apart) or ``max_seconds`` pass.

        Parked objects are not watched: one that misbehaved on the shelf would make every settle
        run to its cap.
        """
        chunk = max(1, round(0.05 / self.model.opt.timestep))
        calm = 0
        watched = np.array(sorted(self.active), dtype=int)
        end = self.time + max_seconds
        self.noslip(False)
        try:
            while self.time < end:
                self.step(chunk)
                if not np.isfinite(self.data.qpos).all():
                    raise SceneError("physics diverged while settling (non-finite state)")
                speed, spin = self.object_speeds()
                calm = calm + 1 if (speed[watched] < linear).all() and (spin[watched] < angular).all() else 0
                if calm >= 2:
                    return True
            return False
        finally:
            self.noslip(True)

    def noslip(self, on: bool) -> None:
        """Noslip's iterations on (what holds a grasped object) or off (nothing held: a pile settling,
        a hand coming down or closing)."""
        self.model.opt.noslip_iterations = self.options.noslip_iterations if on else 0


def sample_specs(set_name: str, count: int, rng: np.random.Generator) -> list[asset_lib.ObjectSpec]:
    """``count`` different objects of a set, chosen at random (one draw of ``rng``), in set order."""
    object_set = asset_lib.load_object_set(set_name)
    if count < 1:
        raise ObjectSetError(f"a scene needs at least one object, got {count}")
    if count > len(object_set.objects):
        raise ObjectSetError(
            f"object set {set_name!r} has {len(object_set.objects)} objects; cannot place {count} different ones"
        )
    chosen = rng.choice(len(object_set.objects), size=count, replace=False)
    return [object_set.objects[i] for i in sorted(chosen)]


def sample_objects(set_name: str, count: int, rng: np.random.Generator) -> list[asset_lib.ObjectAsset]:
    """:func:`sample_specs`, decomposed or from the cache."""
    return [asset_lib.load_object(spec) for spec in sample_specs(set_name, count, rng)]
