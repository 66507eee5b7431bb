"""Every MuJoCo setting that decides contact quality, in one documented place.

The values come from what made the Kinova KG-3 hand hold objects in trials on the development
machine: elliptic friction cones with a high ``impratio``
stop slip, ``noslip_iterations`` removes residual creep, and condim 4 (torsional
friction) keeps a pinched object from spinning about the contact normal.
Scenes and grippers read these values; nothing else sets physics options.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from dm_control import mjcf

if TYPE_CHECKING:
    import mujoco


@dataclass(frozen=True)
class PhysicsOptions:
    """Solver and contact settings applied to every scene."""

    timestep: float = 0.002
    """2 ms: stiff finger-pad contacts stay stable; 1 ms doubles cost for no measured gain."""
    integrator: str = "implicitfast"
    """Damped joints (finger servos, wrist) stay stable at 2 ms without full implicit cost."""
    cone: str = "elliptic"
    """Required with a high impratio; pyramidal cones dropped objects during lifts."""
    impratio: float = 10.0
    """Friction-to-normal impedance ratio; 10 (Menagerie Robotiq) to 20 (robosuite) stop slip."""
    noslip_iterations: int = 10
    """Post-solve slip removal; cuts creep of a held object about 100x. It runs only while something
    is held (:meth:`harness.sim.scene.Scene.noslip`): it acts on every contact, the pile's too, and
    doubles to triples the cost of a step (measured)."""
    solver: str = "Newton"
    iterations: int = 50
    ls_iterations: int = 20
    object_friction: tuple[float, float, float] = (1.0, 0.005, 0.002)
    """Sliding, torsional and rolling friction of household objects (plastic and card on rubber)."""
    object_condim: int = 6
    """Torsional and rolling friction on: a pinched object does not spin about the contact normal,
    and a fruit or ball comes to rest (with condim 4 a lemon rocked on the bin floor for ever)."""
    contact_solref: tuple[float, float] = (0.005, 1.0)
    """Objects and furniture: a 5 ms contact time constant (MuJoCo's 20 ms default let a marker dropped
    into the receptacle sink 10 mm into the floor and spring out of the box)."""
    contact_solimp: tuple[float, float, float] = (0.95, 0.99, 0.001)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    sleep: bool = True
    """MuJoCo's island sleeping: objects at rest in the pile stop costing solver time (a settled
    10-object scene stepped 4-10x faster, measured) and wake when an awake body touches them."""
    sleep_tolerance: float = 0.001
    native_ccd: bool = True
    """MuJoCo's own convex collision, in every scene. dm_control's Kinova ``common.xml`` turns it off
    for the whole model; with libccd instead, a thin sponge resting on the big shelf box was flung off
    at 20 m/s, so every settle in a scene with a hand ran to its time cap."""

    def apply(self, root: mjcf.RootElement) -> None:
        """Write the options into an MJCF model's ``<option>`` and ``<compiler>``."""
        root.option.timestep = self.timestep
        root.option.integrator = self.integrator
        root.option.cone = self.cone
        root.option.impratio = self.impratio
        root.option.noslip_iterations = self.noslip_iterations
        root.option.solver = self.solver
        root.option.iterations = self.iterations
        root.option.ls_iterations = self.ls_iterations
        root.option.gravity = self.gravity
        root.compiler.autolimits = True
        self.apply_contact_defaults(root)

    def apply_contact_defaults(self, root: mjcf.RootElement) -> None:
        """Contact softness for every geom of a model (arena or object) that does not set its own."""
        root.default.geom.solref = self.contact_solref
        root.default.geom.solimp = self.contact_solimp

    def configure(self, model: mujoco.MjModel) -> None:
        """Set the options that the MJCF schema of dm_control does not know, on a compiled model."""
        import mujoco

        flag = int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        model.opt.enableflags = (model.opt.enableflags | flag) if self.sleep else (model.opt.enableflags & ~flag)
        model.opt.sleep_tolerance = self.sleep_tolerance
        ccd = int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
        model.opt.disableflags = (model.opt.disableflags & ~ccd) if self.native_ccd else (model.opt.disableflags | ccd)


DEFAULT_PHYSICS = PhysicsOptions()
