"""How far an object's collision hulls depart from the visual mesh the camera renders.

The camera renders each object's visual mesh; physics collides its convex hulls (CoACD). Where a hull
stands in front of the visual surface, a grasp that the image shows free meets something that is not
in the picture: a convex hull over a stretch of a mug's wall fills the chord inside it, so a pad that
the depth image shows inside the mug lands on the hull. This module measures it the way a camera would
see it: parallel rays, 1 mm apart, along each of the six axis directions of the object's frame, cast at
the visual mesh alone and at the hulls alone (``mujoco.mj_ray``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy import ndimage

from harness.sim.assets import ObjectAsset, object_model
from harness.sim.physics import PhysicsOptions

VISUAL_GROUP, HULL_GROUP = 1, 3
"""The geom groups :func:`harness.sim.assets.object_model` puts the visual mesh and the hulls in."""
DIRECTIONS = tuple((axis, sign) for axis in range(3) for sign in (-1.0, 1.0))
DEEP_M = 0.02
"""A departure this large is more than a pad's thickness: the hull stands where a finger would go."""


@dataclass(frozen=True)
class Departure:
    """One object's hulls against its visual mesh, over the rays of every direction."""

    rays: int
    """Rays that hit the visual mesh or a hull."""
    hull_in_front: int
    """Rays whose first hull hit lies more than the tolerance in front of the visual surface, or beside its
    silhouette by more than the tolerance: collision geometry a camera there would not see."""
    deep_in_front: int
    """Of those, the rays whose hull departs by more than :data:`DEEP_M`."""
    visual_only: int
    """Rays that hit the visual mesh and no hull: surface a camera sees and nothing collides with."""

    def share(self, count: int) -> float:
        return count / self.rays if self.rays else 0.0


def compare_hits(visual: np.ndarray, hull: np.ndarray, spacing_m: float, tolerance_m: float) -> Departure:
    """Two images of first-hit distances along parallel rays (NaN: no hit), the visual mesh's and the hulls'.

    Where both are hit, a hull nearer than the visual surface by more than ``tolerance_m`` departs by the
    difference; where only a hull is hit, it departs by its distance from the visual silhouette (the
    grid's ``spacing_m`` a pixel), so that a hull a hair wider than the mesh at its outline is not counted
    as the object's whole depth.
    """
    seen, hit = ~np.isnan(visual), ~np.isnan(hull)
    both = seen & hit
    in_front = np.zeros(visual.shape)
    in_front[both] = visual[both] - hull[both]
    beside = hit & ~seen
    if beside.any():
        outline = ndimage.distance_transform_edt(~seen) * spacing_m if seen.any() else np.full(visual.shape, np.inf)
        in_front[beside] = outline[beside]
    return Departure(rays=int((seen | hit).sum()), hull_in_front=int((in_front > tolerance_m).sum()),
                     deep_in_front=int((in_front > max(tolerance_m, DEEP_M)).sum()),
                     visual_only=int((seen & ~hit).sum()))


def _hits(model: mujoco.MjModel, data: mujoco.MjData, group: int, axis: int, sign: float,
          lower: np.ndarray, upper: np.ndarray, spacing_m: float) -> np.ndarray:
    """First-hit distances of rays along ``sign`` * axis ``axis``, from outside the box, on a grid across it."""
    across = [a for a in range(3) if a != axis]
    grids = [np.arange(lower[a], upper[a] + spacing_m / 2, spacing_m) for a in across]
    start = upper[axis] + 0.01 if sign < 0 else lower[axis] - 0.01
    direction = np.zeros(3)
    direction[axis] = sign
    groups = np.zeros(6, np.uint8)
    groups[group] = 1
    geom = np.zeros(1, np.int32)
    out = np.full((len(grids[0]), len(grids[1])), np.nan)
    point = np.zeros(3)
    point[axis] = start
    for i, first in enumerate(grids[0]):
        point[across[0]] = first
        for j, second in enumerate(grids[1]):
            point[across[1]] = second
            distance = mujoco.mj_ray(model, data, point, direction, groups, 1, -1, geom)
            if distance >= 0:
                out[i, j] = distance
    return out


@contextmanager
def hulls_opaque(model: mujoco.MjModel) -> Iterator[None]:
    """The hulls made opaque for as long as it lasts: they are drawn clear, and a clear geom is passed over
    by ``mj_ray`` and leaves no depth in a render."""
    hulls = np.flatnonzero(model.geom_group == HULL_GROUP)
    alpha = model.geom_rgba[hulls, 3].copy()
    model.geom_rgba[hulls, 3] = 1.0
    try:
        yield
    finally:
        model.geom_rgba[hulls, 3] = alpha


def hull_departure(model: mujoco.MjModel, vertices: np.ndarray, spacing_m: float = 0.001,
                   tolerance_m: float = 0.005) -> Departure:
    """``model``: one object alone at the origin (its visual mesh and hulls in their groups); ``vertices``
    the visual mesh's and the hulls', which bound the rays (a ray must start outside both)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    lower, upper = vertices.min(axis=0) - 0.01, vertices.max(axis=0) + 0.01
    with hulls_opaque(model):
        parts = [compare_hits(_hits(model, data, VISUAL_GROUP, axis, sign, lower, upper, spacing_m),
                              _hits(model, data, HULL_GROUP, axis, sign, lower, upper, spacing_m), spacing_m,
                              tolerance_m)
                 for axis, sign in DIRECTIONS]
    return Departure(*(sum(getattr(p, name) for p in parts)
                       for name in ("rays", "hull_in_front", "deep_in_front", "visual_only")))


def object_departure(asset: ObjectAsset, tolerance_m: float = 0.005) -> Departure:
    """:func:`hull_departure` of one object's asset, built alone as a scene builds it."""
    root = object_model(asset, PhysicsOptions())
    model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    return hull_departure(model, np.vstack([asset.visual_vertices, *asset.hulls]), tolerance_m=tolerance_m)
