"""The grasp types a policy returns and the jaw geometry it plans for: pure data, no simulator.

Image angles: ``theta`` is measured from the image's +u axis (right) toward image up (-v),
counter-clockwise as the image is shown, and the arrow points from the grasp point toward the
d1 jaw (the three-fingered hand's single finger), as paper A's OAR-model draws it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

ANGLE_BINS = 120
"""Paper A's K: grasp angles in 120 classes over [0, 2 pi), 3 degrees each; bin k covers
[k, k + 1) x 3 degrees. The networks' angle heads and the labels share it."""


@dataclass(frozen=True)
class ImageGrasp:
    """A grasp in the image: the common form that every representation converts to."""

    u: float
    v: float
    theta: float
    width_px: float
    jaw_sizes_px: tuple[float, float] | None = None
    """(d1, d2) footprints across the jaw axis in pixels; None: the gripper's own, mapped by depth."""
    confidence: float = 1.0


@dataclass(frozen=True)
class WorldGrasp:
    """A top-down grasp in the world frame.

    ``yaw`` is the direction of the arrow, from the grasp point toward the d1 jaw, about +z
    from world +x, in [0, 2 pi).
    """

    point: np.ndarray
    """Grasp point: (x, y) midway between the jaws; z the surface height seen there."""
    yaw: float
    opening: float
    """Pre-grasp pad gap, metres."""
    depth: float
    """Height of the TCP (the pads' centres) when the fingers close, metres."""
    width: float = 0.0
    """The grasp width the policy asked for, metres."""


@dataclass(frozen=True, eq=False)  # arrays: compared and hashed by identity
class HandPart:
    """The underside of one part of the hand below the palm, as the descending hand presents it.

    Cells of a grid in the jaw frame (x along the arrow toward the d1 jaw, y to its left, origin at
    the TCP), each with the height of the part's lowest point over it relative to the TCP, tabulated
    against the pad gap because the fingers move with it. The pads that hold objects are checked with
    the jaw footprints (:attr:`JawGeometry.pads`); the parts are the rest (knuckles, a frozen finger),
    which eq. 11 and the d1/d2 footprints do not see (``KinovaParallel``'s frozen finger 3 hangs 45-77 mm
    beside the jaw line).
    """

    name: str
    """What the hand calls it in records (``finger 3``)."""
    openings: np.ndarray
    """Pad gaps the cells were measured at, ascending, metres."""
    cells: np.ndarray
    """(openings, cells, 3): jaw-frame x, y of each cell's centre and the part's lowest z over it
    (NaN for padding where an opening has fewer cells)."""

    def rows_at(self, opening: float) -> tuple[int, int]:
        """The two tabulated gaps around a pad gap (the same one twice at either end)."""
        upper = int(np.clip(np.searchsorted(self.openings, opening), 0, len(self.openings) - 1))
        return max(upper - 1, 0), upper

    def at(self, opening: float) -> np.ndarray:
        """Cells at a pad gap: the union of the two tabulated gaps around it, so never fewer."""
        cells = self.cells[list(self.rows_at(opening))].reshape(-1, 3)
        return cells[np.isfinite(cells[:, 2])]


@dataclass(frozen=True)
class JawGeometry:
    """What the conversion needs to know of a gripper (all metres)."""

    d1: float
    d2: float
    jaw_thickness: float
    max_opening: float
    reach_below_tcp: float
    """How far the pads reach below the TCP."""
    palm_clearance: float = math.inf
    """Height of the palm's lowest point above the TCP."""
    opening_margin: float = 0.02
    """Pre-grasp gap beyond the grasp width."""
    parts: tuple[HandPart, ...] = ()
    """Every other part of the hand that reaches below the palm, measured from the compiled model."""
    pads: tuple[HandPart, ...] = ()
    """The holding pads' undersides (``pad N``), checked with the jaw footprints: the footprints are
    rectangles on the jaw line, and the pads are not quite there (the fingers' arcs are not parallel to
    it, and below the reference angle a pad leans in past the pad gap)."""
    hand: str = ""
    """The gripper's name (``three-finger``, ``parallel``): a policy may keep settings per hand."""

    SCALAR_FIELDS: ClassVar[tuple[str, ...]] = ("d1", "d2", "jaw_thickness", "max_opening", "reach_below_tcp",
                                                "palm_clearance", "opening_margin")

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for ``np.savez``, so a dataset can keep the geometry its labels were made with."""
        arrays = {name: np.asarray(getattr(self, name), float) for name in self.SCALAR_FIELDS}
        arrays["hand"] = np.array(self.hand)
        for kind, parts in (("part", self.parts), ("pad", self.pads)):
            arrays[f"{kind}_names"] = np.array([part.name for part in parts])
            for index, part in enumerate(parts):
                arrays[f"{kind}_{index}_openings"], arrays[f"{kind}_{index}_cells"] = part.openings, part.cells
        return arrays

    @classmethod
    def from_arrays(cls, arrays) -> JawGeometry:
        def read(kind: str) -> tuple[HandPart, ...]:  # no pads: a dataset written before they were kept
            return tuple(HandPart(str(name), np.asarray(arrays[f"{kind}_{index}_openings"]),
                                  np.asarray(arrays[f"{kind}_{index}_cells"]))
                         for index, name in enumerate(arrays.get(f"{kind}_names", ())))

        hand = str(arrays["hand"]) if "hand" in arrays else ""  # datasets written before the field
        return cls(**{name: float(arrays[name]) for name in cls.SCALAR_FIELDS}, parts=read("part"), pads=read("pad"),
                   hand=hand)
