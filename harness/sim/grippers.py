"""Grippers on a free-floating wrist: the Kinova KG-3 three-fingered hand and its parallel-jaw variant.

A gripper is a model part (it adds itself to a scene's MJCF) plus a small controller
(open, close, pre-shape to a width, report its opening). Execution code talks only to
:class:`Gripper`, so a new hand is a new subclass registered in :data:`GRIPPERS`.

Frames: the wrist frame has z up and the fingers hanging below it. The jaw axis is the
hand-frame direction from the d2 jaw (the finger pair) to the d1 jaw (the single finger);
the tool centre point (TCP) is the midpoint between the pads.

Contact settings that make the KG-3 hold objects (measured on the development machine): flat box
pads on the distal links (finger-tip mesh collision off), friction 1.5 with condim 4, the
stiff contact defaults of dm_control's ``common.xml``, and the single finger's force limit
at twice each paired finger's, so the pair does not push the object into the single finger.
"""

from __future__ import annotations

import abc
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from dm_control import mjcf

from harness.contract import HandPart, HarnessError, JawGeometry

WRIST_JOINTS = ("x", "y", "z", "yaw", "pitch", "roll")
HAND_MOUNT_QUAT = (0.0, 1.0, 0.0, 0.0)
"""Half a turn about x: the stock Jaco hand points its fingers up; mounted so, they hang down."""


@dataclass(frozen=True)
class WristConfig:
    """PD servos of the free-floating 6-DoF base; force limits let the hand be blocked by what it hits."""

    kp_linear: float = 3000.0
    kv_linear: float = 120.0
    force_limit: float = 40.0
    kp_angular: float = 60.0
    kv_angular: float = 4.0
    torque_limit: float = 8.0
    home: tuple[float, float, float] = (0.0, -0.6, 0.45)
    """Where the hand waits out of the camera's view while a policy looks at the bin."""


def add_servo(root: mjcf.RootElement, name: str, joint: str, kp: float, kv: float, force_limit: float,
              target_range: tuple[float, float], speed_limit: float = 10.0) -> None:
    """A position servo whose target is an activation that integrates the control (MuJoCo's
    ``intvelocity``): force = kp (target - q) - kv qdot, force-limited. A motion is a target
    speed set once, then a run of ``mj_step`` with no Python per step; the target stops at
    ``target_range`` and may also be set directly (a step target) by writing the activation."""
    root.actuator.add("general", name=name, joint=joint, dyntype="integrator", gaintype="fixed", gainprm=[kp],
                      biastype="affine", biasprm=[0.0, -kp, -kv], actlimited=True, actrange=list(target_range),
                      ctrlrange=[-speed_limit, speed_limit], forcerange=[-force_limit, force_limit])


class Gripper(abc.ABC):
    """A hand on the free-floating wrist. Subclasses define the hand; the wrist is shared."""

    name: str = ""
    d1: float = 0.0
    """Footprint of the single (d1) jaw across the jaw axis, metres."""
    d2: float = 0.0
    """Footprint of the d2 jaw (for the KG-3, the finger pair) across the jaw axis, metres."""
    max_opening: float = 0.0
    """Widest gap between the pads, metres."""
    jaw_thickness: float = 0.02
    """Extent of a jaw along the jaw axis, for checking that a jaw fits beside an object."""

    def __init__(self, wrist: WristConfig = WristConfig()) -> None:
        self.wrist = wrist
        self._bound = False
        self._jaws: JawGeometry | None = None

    # ------------------------------------------------------------ model

    @abc.abstractmethod
    def hand_model(self) -> mjcf.RootElement:
        """The hand, fingers pointing down -z of its root frame, with a site named ``tcp``."""

    def attach(self, root: mjcf.RootElement) -> None:
        """Add the wrist (six servoed joints, gravity compensated) and the hand to a scene."""
        base = root.worldbody.add("body", name="wrist", gravcomp=1)
        base.add("inertial", pos=[0, 0, 0], mass=0.5, diaginertia=[0.002, 0.002, 0.002])
        for axis, name in zip(("1 0 0", "0 1 0", "0 0 1"), ("x", "y", "z"), strict=True):
            base.add("joint", name=f"wrist_{name}", type="slide", axis=axis, damping=5.0, armature=0.1)
        for axis, name in zip(("0 0 1", "0 1 0", "1 0 0"), ("yaw", "pitch", "roll"), strict=True):
            base.add("joint", name=f"wrist_{name}", type="hinge", axis=axis, damping=0.5, armature=0.01)
        for name in WRIST_JOINTS:
            linear = name in ("x", "y", "z")
            kp = self.wrist.kp_linear if linear else self.wrist.kp_angular
            limit = self.wrist.force_limit if linear else self.wrist.torque_limit
            reach = 3.0 if linear else 7.0
            add_servo(root, f"wrist_{name}", f"wrist_{name}", kp,
                      self.wrist.kv_linear if linear else self.wrist.kv_angular, limit, (-reach, reach))
        hand = self.hand_model()
        for body in hand.find_all("body"):
            body.gravcomp = 1
        base.add("site", name="hand_mount", quat=list(HAND_MOUNT_QUAT)).attach(hand)
        self._hand_prefix = hand.model + "/"

    def bind(self, model: mujoco.MjModel) -> None:
        """Look up ids in the compiled scene; subclasses extend it for their fingers."""
        self.model = model
        self.wrist_qpos = np.array([model.jnt_qposadr[model.joint(f"wrist_{n}").id] for n in WRIST_JOINTS])
        self.wrist_dof = np.array([model.jnt_dofadr[model.joint(f"wrist_{n}").id] for n in WRIST_JOINTS])
        self.wrist_actuators = np.array([model.actuator(f"wrist_{n}").id for n in WRIST_JOINTS])
        self.wrist_targets = model.actuator_actadr[self.wrist_actuators]
        """Where in ``data.act`` each wrist servo's target is."""
        wrist_body = model.body("wrist").id
        self.wrist_body = wrist_body
        self._jaws = None
        self.body_ids = np.array([b for b in range(model.nbody) if self._descends_from(model, b, wrist_body)])
        self.geom_ids = np.nonzero(np.isin(model.geom_bodyid, self.body_ids))[0]
        self._bound = True

    @staticmethod
    def _descends_from(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
        while body > 0:
            if body == ancestor:
                return True
            body = model.body_parentid[body]
        return False

    # ------------------------------------------------------------ wrist

    def park(self, data: mujoco.MjData) -> None:
        """Wait at the home pose, out of the camera's view, fingers open."""
        self.set_wrist_pose(data, [*self.wrist.home, 0.0, 0.0, 0.0])
        self.set_open(data)

    def wrist_pose(self, data: mujoco.MjData) -> np.ndarray:
        """(x, y, z, yaw, pitch, roll) of the wrist joints; the slides measure world coordinates."""
        return data.qpos[self.wrist_qpos].copy()

    def set_wrist_pose(self, data: mujoco.MjData, pose: Sequence[float]) -> None:
        """Place the wrist (and its servo targets) at a pose, at rest: only for free space."""
        data.qpos[self.wrist_qpos] = pose
        data.qvel[self.wrist_dof] = 0.0
        self.command_wrist(data, pose)

    def wrist_target(self, data: mujoco.MjData) -> np.ndarray:
        """The wrist servos' present targets (x, y, z, yaw, pitch, roll)."""
        return data.act[self.wrist_targets].copy()

    def command_wrist(self, data: mujoco.MjData, pose: Sequence[float] | np.ndarray) -> None:
        """Servo the wrist toward a fixed pose."""
        data.act[self.wrist_targets] = pose
        data.ctrl[self.wrist_actuators] = 0.0

    def drive_wrist(self, data: mujoco.MjData, velocity: Sequence[float] | np.ndarray) -> None:
        """Move the wrist's targets at a constant velocity (per second, in joint units) until changed."""
        data.ctrl[self.wrist_actuators] = velocity

    @abc.abstractmethod
    def tcp(self, data: mujoco.MjData) -> np.ndarray:
        """Present TCP (midpoint between the pads, at their centre height), world frame."""

    @abc.abstractmethod
    def reach_below_tcp(self, width: float) -> float:
        """How far the lowest pad point is below the TCP with the fingers at ``width``, metres."""

    @abc.abstractmethod
    def tcp_offset(self, width: float) -> np.ndarray:
        """TCP minus wrist position, in the wrist frame, with the fingers pre-shaped to ``width``."""

    # ------------------------------------------------------------ fingers

    @property
    @abc.abstractmethod
    def jaw_axis_yaw(self) -> float:
        """Angle of the d2 -> d1 jaw direction in the hand frame (radians about z)."""

    @property
    @abc.abstractmethod
    def pad_geoms(self) -> np.ndarray:
        """Geom ids of the surfaces that hold objects."""

    @property
    @abc.abstractmethod
    def pad_fingers(self) -> list[int]:
        """For each of :attr:`pad_geoms`, its finger: 1 for the d1 jaw, 2 or 3 for the opposing jaw."""

    @abc.abstractmethod
    def geom_parts(self) -> list[str]:
        """For each of the hand's geoms, the part it belongs to (``finger N`` or ``palm``), for records."""

    @abc.abstractmethod
    def command_opening(self, data: mujoco.MjData, width: float) -> None:
        """Drive the fingers toward a pad gap of ``width`` metres (call every control tick)."""

    @abc.abstractmethod
    def command_close(self, data: mujoco.MjData) -> None:
        """Close with full force until stalled."""

    @abc.abstractmethod
    def opening(self, data: mujoco.MjData) -> float:
        """Present pad gap, metres."""

    @abc.abstractmethod
    def finger_speed(self, data: mujoco.MjData) -> float:
        """Fastest finger joint speed, rad/s (near 0 when stalled)."""

    def set_open(self, data: mujoco.MjData) -> None:  # noqa: B027 -- an optional hook, a no-op by default
        """Put the fingers fully open at rest (with the wrist, only in free space)."""

    def set_shape(self, data: mujoco.MjData, width: float) -> None:  # noqa: B027 -- an optional hook
        """Put the fingers at rest, pre-shaped to a pad gap of ``width`` (with the wrist, only in free space)."""

    palm_clearance: float = 0.04
    """Height of the palm's lowest point above the TCP, metres."""

    def hand_parts(self) -> tuple[HandPart, ...]:
        """Parts below the palm besides the holding pads, measured from the compiled model (after :meth:`bind`)."""
        return ()

    def holding_pads(self) -> tuple[HandPart, ...]:
        """The holding pads' undersides as the descending hand presents them (after :meth:`bind`)."""
        return ()

    def jaws(self) -> JawGeometry:
        """The jaw geometry that image-plane grasps are converted with (after :meth:`bind`; measured once)."""
        if self._jaws is None:
            self._jaws = self._measure_jaws()
        return self._jaws

    def _measure_jaws(self) -> JawGeometry:
        widths = np.linspace(0.01, self.max_opening, 20)
        return JawGeometry(d1=self.d1, d2=self.d2, jaw_thickness=self.jaw_thickness, max_opening=self.max_opening,
                           reach_below_tcp=max(self.reach_below_tcp(w) for w in widths),
                           palm_clearance=self.palm_clearance, parts=self.hand_parts(), pads=self.holding_pads(),
                           hand=self.name)


_SURFACE_SAMPLES: dict[tuple, np.ndarray] = {}
"""Surface samples by geom name, type, size and spacing: every scene compiles the same hand."""


def _surface_samples(model: mujoco.MjModel, geom: int, spacing: float) -> np.ndarray:
    """Points no more than ``spacing`` apart over a box or mesh geom's surface, in the geom's frame."""
    key = (model.geom(geom).name, int(model.geom_type[geom]), tuple(model.geom_size[geom].round(6)), spacing)
    if key not in _SURFACE_SAMPLES:
        _SURFACE_SAMPLES[key] = _sample_surface(model, geom, spacing)
    return _SURFACE_SAMPLES[key]


def _sample_surface(model: mujoco.MjModel, geom: int, spacing: float) -> np.ndarray:
    if model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_BOX:
        size = model.geom_size[geom]
        faces = []
        for axis in range(3):
            others = [k for k in range(3) if k != axis]
            a, b = (np.linspace(-size[k], size[k], max(2, int(np.ceil(2 * size[k] / spacing)) + 1)) for k in others)
            grid = np.stack(np.meshgrid(a, b, indexing="ij"), -1).reshape(-1, 2)
            for sign in (-1.0, 1.0):
                face = np.empty((len(grid), 3))
                face[:, others], face[:, axis] = grid, sign * size[axis]
                faces.append(face)
        return np.concatenate(faces)
    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
        raise HarnessError(f"no surface sampling for geom type {model.geom_type[geom]} ({model.geom(geom).name})")
    mesh = model.geom_dataid[geom]
    vertices = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
    triangles = vertices[model.mesh_face[model.mesh_faceadr[mesh]:model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]]
    points = [vertices]
    edges = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    for count in np.unique(np.ceil(edges / spacing).astype(int)):
        if count < 2:
            continue
        i, j = np.meshgrid(np.arange(count + 1), np.arange(count + 1), indexing="ij")
        keep = i + j <= count
        weights = np.stack([i[keep], j[keep]], -1) / count  # barycentric grid over the triangle
        group = triangles[np.ceil(edges / spacing).astype(int) == count]
        points.append((group[:, None, 0] + weights[None, :, :1] * (group[:, None, 1] - group[:, None, 0])
                       + weights[None, :, 1:] * (group[:, None, 2] - group[:, None, 0])).reshape(-1, 3))
    samples = np.concatenate(points)
    # One point per spacing-sized voxel: dense enough, and a fifth of the points to move at every finger angle.
    _, first = np.unique(np.floor(samples / spacing).astype(np.int64), axis=0, return_index=True)
    return samples[np.sort(first)]


def _underside(points: np.ndarray, cell: float) -> np.ndarray:
    """(x, y) cell centres of a grid over points and the lowest z of the points in each cell."""
    keys = np.floor(points[:, :2] / cell).astype(np.int64)
    low = keys.min(axis=0)
    keys -= low
    rows = int(keys[:, 1].max()) + 1
    flat = keys[:, 0] * rows + keys[:, 1]
    grid = np.full(int(flat.max()) + 1, np.inf)
    order = np.argsort(-points[:, 2])
    grid[flat[order]] = points[order, 2]  # written highest first, so each cell keeps its lowest point
    filled = np.nonzero(np.isfinite(grid))[0]
    return np.column_stack([(np.column_stack([filled // rows, filled % rows]) + low + 0.5) * cell, grid[filled]])


def _pad_frame(inward: np.ndarray, along: np.ndarray) -> np.ndarray:
    """Rotation whose columns are (width, length, thickness) axes of a pad facing ``inward``."""
    n = inward / np.linalg.norm(inward)
    a = along - (along @ n) * n
    a /= np.linalg.norm(a)
    return np.column_stack([np.cross(a, n), a, n])


class KinovaKG3(Gripper):
    """The Kinova KG-3 (dm_control's Jaco hand): finger 1 opposes fingers 2 and 3.

    The single finger is on the hand's +x side and the pair on -x, so the jaw axis is +x.
    """

    name = "three-finger"
    pad_size = (0.021, 0.030, 0.005)
    """Width, length and thickness of a pad (metres)."""
    pad_proud = 0.0015
    """How far a pad stands out of the finger's inner face."""
    pad_friction = (1.5, 0.01, 0.0002)
    single_finger_torque = 2.0
    paired_finger_torque = 1.0
    finger_speed_limit = 3.0
    """Closing speed of a finger's servo target, rad/s."""
    finger_kp = 80.0
    finger_kv = 10.0
    """Finger servo gains: stiff enough to hold a pre-shaped width while descending; every grasp
    squeezes at the force limit, which the target (run on to the closed stop) saturates."""
    frozen_fingers: tuple[int, ...] = ()
    frozen_angle = 0.15
    """Joint angle a frozen finger is held at (the joint's range is 0.15-1.35 rad; 0.15 is open)."""
    part_cell = 0.0015
    """Grid of the measured underside of the hand's parts, metres: about a camera pixel at the bin."""
    reference_angle = 0.45
    """Finger angle at which the pads' faces are vertical. Closer than this (most household
    widths), the pads lean in at the bottom as real fingertips do, so flat objects are pinched
    at the tips rather than missed by the pads' upper edges."""

    def __init__(self, wrist: WristConfig = WristConfig()) -> None:
        super().__init__(wrist)
        self._active = [f for f in (1, 2, 3) if f not in self.frozen_fingers]

    @property
    def d1(self) -> float:  # type: ignore[override]
        return self.pad_size[0]

    @property
    def d2(self) -> float:  # type: ignore[override]
        """The pair's footprint: both pads and the gap between them. The parallel jaw keeps it: its frozen
        finger 3 hangs farther out (45-77 mm from the jaw line) and is checked as a hand part instead."""
        return 0.062 + self.pad_size[0]

    max_opening = 0.105
    jaw_thickness = 0.02

    def hand_model(self) -> mjcf.RootElement:
        from dm_control.entities.manipulators.kinova import JacoHand

        hand = JacoHand(name="kg3").mjcf_model
        for actuator in hand.find_all("actuator"):
            actuator.remove()
        pads = self._pad_placements(JacoHand(name="kg3").mjcf_model)
        # A class of their own: under the distal class the stock mesh would be fitted as the box.
        hand.default.add("default", dclass="pad").geom.set_attributes(type="box", condim=4, friction=self.pad_friction,
                                                                       solref=[0.004, 1], rgba=[0.9, 0.3, 0.2, 1])
        for finger in (1, 2, 3):
            hand.find("geom", f"finger_tip_{finger}").set_attributes(contype=0, conaffinity=0)
            position, quat = pads[finger]
            hand.find("body", f"b_finger_tip_{finger}").add(
                "geom", name=f"pad_{finger}", dclass="pad", size=[s / 2 for s in self.pad_size], pos=position,
                quat=quat, mass=0.005,
            )
        for finger in self._active:
            limit = self.single_finger_torque if finger == 1 else self.paired_finger_torque
            add_servo(hand, f"finger_{finger}", f"finger_{finger}", self.finger_kp, self.finger_kv, limit,
                      (0.15, 1.35), self.finger_speed_limit)
        for finger in self.frozen_fingers:
            hand.equality.add("joint", name=f"freeze_{finger}", joint1=f"finger_{finger}",
                              polycoef=[self.frozen_angle, 0, 0, 0, 0])
        return hand

    def _pad_placements(self, hand: mjcf.RootElement) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """Pad pose in each distal link's frame, from the finger mesh of a scratch hand at the reference angle."""
        scratch = mjcf.RootElement()
        scratch.worldbody.add("site", name="mount", quat=list(HAND_MOUNT_QUAT)).attach(hand)
        model = mujoco.MjModel.from_xml_string(scratch.to_xml_string(), scratch.get_assets())
        data = mujoco.MjData(model)
        data.qpos[:] = self.reference_angle
        mujoco.mj_kinematics(model, data)
        placements = {}
        for finger in (1, 2, 3):
            geom = model.geom(f"kg3/finger_tip_{finger}").id
            body = model.geom_bodyid[geom]
            mesh = model.geom_dataid[geom]
            local = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
            world = data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T
            inward = np.array([-1.0, 0.0, 0.0]) if finger == 1 else np.array([1.0, 0.0, 0.0])
            rotation = _pad_frame(inward, np.array([0.0, 0.0, -1.0]))
            along = world @ rotation[:, 1]
            centre_along = along.max() - self.pad_size[1] / 2 - 0.002
            band = world[np.abs(along - centre_along) < self.pad_size[1] / 2]
            face = (band @ rotation[:, 2]).max()
            across = band @ rotation[:, 0]
            centre = (rotation[:, 1] * centre_along + rotation[:, 2] * (face + self.pad_proud - self.pad_size[2] / 2)
                      + rotation[:, 0] * (across.max() + across.min()) / 2)
            body_rotation = data.xmat[body].reshape(3, 3)
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, (body_rotation.T @ rotation).ravel())
            placements[finger] = (body_rotation.T @ (centre - data.xpos[body]), quat)
        return placements

    def bind(self, model: mujoco.MjModel) -> None:
        super().bind(model)
        prefix = self._hand_prefix
        self.finger_qpos = {f: model.jnt_qposadr[model.joint(f"{prefix}finger_{f}").id] for f in (1, 2, 3)}
        self.finger_dof = {f: model.jnt_dofadr[model.joint(f"{prefix}finger_{f}").id] for f in (1, 2, 3)}
        self.finger_actuators = {f: model.actuator(f"{prefix}finger_{f}").id for f in self._active}
        self.finger_targets = {f: int(model.actuator_actadr[a]) for f, a in self.finger_actuators.items()}
        self._pads = np.array([model.geom(f"{prefix}pad_{f}").id for f in (1, 2, 3)])
        self._commanded = (float("nan"), 0.0)
        self._jaw_axis_yaw = 0.0
        self._jaw_axis_yaw = self._measure_jaw_axis(model)
        self._part_samples = self._part_surfaces(model)
        self._part_samples.update({f"pad {finger}": [(int(geom), _surface_samples(model, int(geom), self.part_cell))]
                                   for finger, geom in zip(self._active, self.pad_geoms.tolist(), strict=True)})
        self._measure_openings(model)

    def _part_surfaces(self, model: mujoco.MjModel) -> dict[str, list[tuple[int, np.ndarray]]]:
        """Surface samples of each finger's colliding geoms other than the holding pads (knuckles, a frozen pad)."""
        holding = set(self.pad_geoms.tolist())
        parts: dict[str, list[tuple[int, np.ndarray]]] = {}
        for finger in (1, 2, 3):
            bodies = {model.body(f"{self._hand_prefix}{name}_{finger}").id for name in ("b_finger", "b_finger_tip")}
            parts[f"finger {finger}"] = [(int(g), _surface_samples(model, int(g), self.part_cell))
                                         for g in self.geom_ids if model.geom_bodyid[g] in bodies
                                         and int(g) not in holding
                                         and (model.geom_contype[g] or model.geom_conaffinity[g])]
        return parts

    def _measure_jaw_axis(self, model: mujoco.MjModel) -> float:
        """The KG-3's jaw axis is the hand's +x: finger 1 faces the middle of the pair."""
        return 0.0

    def _pad_faces(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[int, np.ndarray]:
        faces = {}
        for finger, geom in zip((1, 2, 3), self._pads, strict=True):
            rotation = data.geom_xmat[geom].reshape(3, 3)
            faces[finger] = data.geom_xpos[geom] + rotation[:, 2] * self.pad_size[2] / 2
        return faces

    def _opposing(self) -> list[int]:
        return [f for f in (2, 3) if f not in self.frozen_fingers]

    def _gap(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        """Pad gap along the jaw axis, between the single pad and the nearest opposing pad."""
        faces = self._pad_faces(model, data)
        yaw = data.qpos[self.wrist_qpos[3]] + self.jaw_axis_yaw
        axis = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        return float(min((faces[1] - faces[f]) @ axis for f in self._opposing()))

    def tcp(self, data: mujoco.MjData) -> np.ndarray:
        faces = self._pad_faces(self.model, data)
        opposing = np.mean([faces[f] for f in self._opposing()], axis=0)
        return (faces[1] + opposing) / 2

    def _measure_openings(self, model: mujoco.MjModel) -> None:
        """Pad gap and TCP offset against finger angle, by forward kinematics of this very model."""
        data = mujoco.MjData(model)
        angles = np.linspace(0.15, 1.35, 49)
        gaps, offsets, reach, clearance = [], [], [], []
        undersides: dict[str, list[np.ndarray]] = {name: [] for name in self._part_samples}
        yaw = self.jaw_axis_yaw  # the wrist is at yaw 0 here, so world axes rotated by it are the jaw frame's
        to_jaw = np.array([[np.cos(yaw), np.sin(yaw), 0.0], [-np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        corners = (np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
                   * np.array(self.pad_size) / 2)
        for angle in angles:
            for finger in (1, 2, 3):
                data.qpos[self.finger_qpos[finger]] = self.frozen_angle if finger in self.frozen_fingers else angle
            mujoco.mj_kinematics(model, data)
            gaps.append(self._gap(model, data))
            tcp = self.tcp(data)
            offsets.append(tcp - data.xpos[self.wrist_body])
            lowest = min((data.geom_xpos[g] + corners @ data.geom_xmat[g].reshape(3, 3).T)[:, 2].min()
                         for g in self._pads)
            reach.append(tcp[2] - lowest)
            clearance.append(self._lowest_non_pad(model, data) - tcp[2])
            for part, samples in self._part_samples.items():
                if samples:
                    points = np.concatenate([data.geom_xpos[g] + local @ data.geom_xmat[g].reshape(3, 3).T
                                             for g, local in samples])
                    undersides[part].append(_underside((points - tcp) @ to_jaw.T, self.part_cell))
        self._angles, self._gaps, self._offsets = angles, np.array(gaps), np.array(offsets)
        self._undersides = undersides
        self._reach = np.array(reach)
        self.palm_clearance = float(min(clearance))
        self.max_opening = float(self._gaps.max())

    def _lowest_non_pad(self, model: mujoco.MjModel, data: mujoco.MjData) -> float:
        """Lowest point of the palm (the colliding geoms of the hand body itself), world z.

        The knuckles and a frozen finger reach lower; :meth:`hand_parts` gives them to the conversion.
        """
        lowest = np.inf
        palm = model.body(self._hand_prefix + "hand").id
        for geom in self.geom_ids:
            if model.geom_bodyid[geom] != palm or (model.geom_contype[geom] == 0 and model.geom_conaffinity[geom] == 0):
                continue
            if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            mesh = model.geom_dataid[geom]
            local = model.mesh_vert[model.mesh_vertadr[mesh]:model.mesh_vertadr[mesh] + model.mesh_vertnum[mesh]]
            lowest = min(lowest,
                         float((data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T)[:, 2].min()))
        return lowest

    def hand_parts(self) -> tuple[HandPart, ...]:
        """Each finger's knuckle (and a frozen finger's pad) as the descending hand presents it, where it
        reaches below the palm: the holding pads are :meth:`holding_pads`."""
        return tuple(self._tabulated(name) for name, cells in self._undersides.items()
                     if name.startswith("finger") and cells
                     and min(float(c[:, 2].min()) for c in cells) < self.palm_clearance)

    def holding_pads(self) -> tuple[HandPart, ...]:
        """Each active finger's pad (``pad N``), as :meth:`hand_parts` tabulates the fingers."""
        return tuple(self._tabulated(name) for name in self._undersides if name.startswith("pad"))

    def _tabulated(self, name: str) -> HandPart:
        """One part's underside at every measured gap, the gaps ascending."""
        cells = self._undersides[name]
        order = np.argsort(self._gaps)
        table = np.full((len(cells), max(len(c) for c in cells), 3), np.nan)
        for row, c in enumerate(cells):
            table[row, :len(c)] = c
        return HandPart(name, self._gaps[order], table[order])

    def angle_for_opening(self, width: float) -> float:
        return float(np.interp(width, self._gaps[::-1], self._angles[::-1]))

    def reach_below_tcp(self, width: float) -> float:
        return float(np.interp(self.angle_for_opening(width), self._angles, self._reach))

    def tcp_offset(self, width: float) -> np.ndarray:
        angle = self.angle_for_opening(width)
        return np.array([np.interp(angle, self._angles, self._offsets[:, k]) for k in range(3)])

    @property
    def jaw_axis_yaw(self) -> float:
        return self._jaw_axis_yaw

    @property
    def pad_geoms(self) -> np.ndarray:
        return self._pads[[f - 1 for f in self._active]]

    @property
    def pad_fingers(self) -> list[int]:
        """The finger each of :attr:`pad_geoms` belongs to (1 is the d1 jaw; 2 and 3 are the d2 jaw)."""
        return list(self._active)

    def geom_parts(self) -> list[str]:
        """A name for the part each of :attr:`geom_ids` belongs to: ``finger N`` or ``palm``."""
        names = [self.model.body(int(self.model.geom_bodyid[g])).name for g in self.geom_ids]
        return [next((f"finger {f}" for f in (1, 2, 3) if name.endswith((f"finger_{f}", f"tip_{f}"))),
                     "palm") for name in names]

    def command_opening(self, data: mujoco.MjData, width: float) -> None:
        if width != self._commanded[0]:
            self._commanded = (width, self.angle_for_opening(width))
        for finger, actuator in self.finger_actuators.items():
            data.act[self.finger_targets[finger]] = self._commanded[1]
            data.ctrl[actuator] = 0.0

    def command_close(self, data: mujoco.MjData) -> None:
        """Run each finger's target toward the closed stop at the closing speed, starting just ahead of
        the finger (the lag of a servo tracking that speed), so the finger closes at that speed at once;
        a finger already squeezing keeps its target."""
        lead = self.finger_kv * self.finger_speed_limit / self.finger_kp
        for finger, actuator in self.finger_actuators.items():
            target = self.finger_targets[finger]
            data.act[target] = max(data.act[target], data.qpos[self.finger_qpos[finger]] + lead)
            data.ctrl[actuator] = self.finger_speed_limit

    def opening(self, data: mujoco.MjData) -> float:
        return self._gap(self.model, data)

    def finger_speed(self, data: mujoco.MjData) -> float:
        return float(max(abs(data.qvel[self.finger_dof[f]]) for f in self._active))

    def set_open(self, data: mujoco.MjData) -> None:
        self._set_fingers(data, 0.15)

    def set_shape(self, data: mujoco.MjData, width: float) -> None:
        self._set_fingers(data, self.angle_for_opening(width))

    def _set_fingers(self, data: mujoco.MjData, angle: float) -> None:
        for finger in (1, 2, 3):
            data.qpos[self.finger_qpos[finger]] = self.frozen_angle if finger in self.frozen_fingers else angle
            data.qvel[self.finger_dof[finger]] = 0.0
        for finger, actuator in self.finger_actuators.items():
            data.act[self.finger_targets[finger]] = angle
            data.ctrl[actuator] = 0.0


class KinovaParallel(KinovaKG3):
    """Paper A's parallel jaw: the KG-3 with finger 3 frozen open, finger 1 against finger 2.

    Finger 2 sits off the hand's x axis, so the jaw axis is the line from finger 2's pad to
    finger 1's and the TCP lies on that line; the two active fingers get equal torque.

    Why open: the KG-3's distal link is rigid on the proximal one here, so nowhere in the joint's
    range (0.15-1.35 rad) does finger 3 fold above the pads' plane. Measured in the jaw frame, at
    the closed stop its pad sits 6-48 mm beside the jaw line, 4-14 mm below the TCP, on whatever
    is being grasped; at the open stop it is farthest out, 42-78 mm beside the line and 5-15 mm
    below the TCP. It stays open, and the conversion checks it as the hand part ``finger 3``
    (:meth:`hand_parts`), so a grasp that would put it on the bin wall or a neighbour is refused.
    """

    name = "parallel"
    frozen_fingers = (3,)
    single_finger_torque = 1.5
    paired_finger_torque = 1.5

    def _measure_jaw_axis(self, model: mujoco.MjModel) -> float:
        data = mujoco.MjData(model)
        for finger in (1, 2):
            data.qpos[self.finger_qpos[finger]] = self.reference_angle
        data.qpos[self.finger_qpos[3]] = self.frozen_angle
        mujoco.mj_kinematics(model, data)
        faces = self._pad_faces(model, data)
        direction = faces[1] - faces[2]
        return float(np.arctan2(direction[1], direction[0]))


GRIPPERS: dict[str, type[Gripper]] = {cls.name: cls for cls in (KinovaKG3, KinovaParallel)}


def make_gripper(name: str) -> Gripper:
    if name not in GRIPPERS:
        raise HarnessError(f"unknown gripper {name!r}; available: {', '.join(sorted(GRIPPERS))}")
    return GRIPPERS[name]()
