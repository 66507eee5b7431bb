"""The one place a simulated world is put together: scene, gripper, overhead camera and executor.

The runner, a single grasp, the benchmarks, dataset generation, label precision and the ``scene``
command all need the same pieces wired the same way (the hand attached before the model compiles,
the camera looking at that scene, the executor driving that hand). Building them here keeps the
wiring, and the order of every random draw, identical for all of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from types import TracebackType

import mujoco
import numpy as np

from harness.sim import assets
from harness.sim.camera import DepthNoise, OverheadCamera
from harness.sim.execution import Executor
from harness.sim.grippers import Gripper, make_gripper
from harness.sim.scene import Scene


@dataclass
class World:
    """A built scene with what looks at it and what acts in it; close it (or use ``with``) to free the renderer.

    The camera's renderer holds a GL context, so it is made when :attr:`camera` is first read: a
    world that is only measured (jaw geometry, build and settle timings) never opens one.
    """

    scene: Scene
    gripper: Gripper | None
    executor: Executor | None
    """``None`` when the world has no gripper (dataset scenes): nothing can be executed in it."""
    depth_noise: DepthNoise | None = None
    settle_seconds: float | None = None
    """Simulated seconds the objects took to settle when the factory dropped them, else ``None``."""
    _camera: OverheadCamera | None = field(default=None, init=False, repr=False)

    @property
    def camera(self) -> OverheadCamera:
        """The overhead camera (what policies see), made on first use."""
        if self._camera is None:
            self._camera = OverheadCamera(self.scene, self.depth_noise)
        return self._camera

    def close(self) -> None:
        """Free the camera's renderer, if one was made; the world may be closed more than once."""
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def __enter__(self) -> World:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


def build_world(objects: Sequence[assets.ObjectSpec | assets.ObjectAsset], gripper: str | None = None, *,
                rng: np.random.Generator | None = None, depth_noise: bool = False) -> World:
    """A scene of ``objects`` with the named ``gripper`` (or none), its camera and executor.

    With ``rng`` the objects are dropped into the bin with it and settled (the only draws the
    factory makes, the same a hand-built scene's ``drop`` makes); without, they stay parked on the shelf,
    where :class:`Scene` puts them (still in ``scene.active``: a caller that drops later decides that).
    ``depth_noise`` gives the camera the default :class:`DepthNoise`. Raises
    :class:`~harness.contract.SceneError` if the scene does not compile or will not settle.
    """
    loaded = [assets.load_object(o) if isinstance(o, assets.ObjectSpec) else o for o in objects]
    hand = make_gripper(gripper) if gripper is not None else None
    scene = Scene(loaded, gripper=hand)
    settle_seconds = scene.drop(rng) if rng is not None else None
    executor = Executor(scene) if hand is not None else None
    return World(scene, hand, executor, DepthNoise() if depth_noise else None, settle_seconds)


def twin_world(world: World, gripper: str | None) -> World:
    """The same objects, where and as they lie in ``world`` now, with another hand (or none).

    For checking one scene's grasps with two hands: the poses and which objects are in play are
    copied, the velocities zeroed (the objects lie at rest when a scene is labelled); the twin's
    physics is its own, so a hand rehearsing in it never touches ``world``.
    """
    source = world.scene
    twin = build_world(source.objects, gripper)
    scene = twin.scene
    for index in range(len(source.objects)):
        scene.set_object_pose(index, source.data.qpos[source.qpos_adr[index]:source.qpos_adr[index] + 3],
                              source.data.qpos[source.qpos_adr[index] + 3:source.qpos_adr[index] + 7])
    scene.active = set(source.active)
    scene.data.time = source.data.time
    mujoco.mj_forward(scene.model, scene.data)
    return twin
