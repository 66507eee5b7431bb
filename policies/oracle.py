"""The oracle: grasps chosen from ground truth, the cheap reference every table can be read against.

Candidates span the space the hand allows, for every object in view (or the trial's target): points over the
object's top surface near its centre of mass, jaw directions every 15 degrees, and for each the chord across
the object that the descending jaws must straddle, measured at three depths below the point (a ball's widest
circle, the shoulders of a box, the rim of a cup) over each jaw's own width (the d2 pair's 8.3 cm takes in a
banana's curve), plus a wider opening. Every candidate is ranked by how far it grasps from the centre of mass,
how wide it opens, how much room both jaws have to come down (the wider d2 jaw is put on the side with more
room), whether it closes along a long object's axis and how high its object lies in the pile; ties are broken
with the step's generator, so a grasp that was blocked is not repeated unchanged. Of the candidates the
harness's image-to-world conversion (paper A, eq. 11, and the jaw footprints) would execute, the first
``rerank`` in that order are then re-ordered by a success score fitted to rehearsals in piles
(:mod:`policies.oracle_score`), which weighs what the rules cannot (a small light object is pushed where a
heavy one is held; a hand stopped short of the grasp point pinches only the object's top);
``score="geometric"``, and every step with a target named, keep the cost's order alone. A candidate like one
that was just blocked here (the truth's ``blocked``: nothing has moved since) goes to the back; an object on
which a grasp failed (the truth's ``failed``), lying as it did then, comes after the others, and that grasp
after its other grasps; once the object has moved, the same grasp on it (carried in its own frame) still
comes after its others. Of the candidates the score does not re-order, one whose TCP the conversion would
leave above its grasp point's surface (the truth's ``descent``) is tried after the others: its pads would
pinch only the object's top.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy import ndimage

from harness.contract import (
    FailedGrasp,
    GroundTruth,
    ImageGrasp,
    JawGeometry,
    Observation,
    Policy,
    PolicyError,
    Provenance,
    world_to_pixel,
)
from policies.oracle_score import DEFAULT_PATH, SuccessScore

SHALLOW_BELOW_M = 0.0
"""A candidate whose TCP would not come down below its grasp point's surface (the hand stopped by what lies
around it) pinches only the top of its object, and a round one slips out. Before they were tried after the
others, such grasps succeeded in 85 % of 175 of the oracle's Table V steps with the parallel jaw and in 95 %
of 132 with three fingers, against 99 % for the others; in two more seeds of ``clutter10``, 87 % of 112
against 97 % with the parallel jaw."""
SHALLOW_HELD = 16
"""The most shallow candidates held back while deeper ones are looked for: each look costs a conversion."""

FAR_POINTS_PER_OBJECT = 96
"""Grasp points per object when no candidate near a centre of mass is executable: every point of an
18 cm banana at the 1 cm spacing."""


@dataclass(frozen=True)
class CandidateSpace:
    """Where ground-truth candidates are looked for (metres, degrees)."""

    angle_step_deg: float = 15.0
    point_spacing_m: float = 0.01
    points_per_object: int = 24
    """The grasp points nearest the centre of mass that are kept."""
    reach_from_com_m: float = 0.05
    chord_depths_m: tuple[float, ...] = (0.045, 0.015, 0.006)
    """Below the grasp point's surface, what of the object the jaws must straddle, in order of
    preference: all the pads pass on their deepest descent (3 cm plus their reach), halfway, and
    just under the point (a cup's rim)."""
    jaw_gap_m: float = 0.004
    """Added beside the chord on each side, so that each jaw lands clear of the object."""
    wider_m: float = 0.012
    """The wider opening tried for each chord."""
    along_weight: float = 3.0
    """Cost of closing the jaws along a long object's axis (:func:`_along_long_axis`)."""
    centre_weight: float = 1.0
    """Cost of a centimetre between the grasp and the centre of mass, against a centimetre of missing
    room for a jaw (2), a centimetre of width (0.3) or a shallower chord (1)."""


@dataclass
class Candidates:
    """Candidates as arrays (image-plane grasps), with the cost they are ranked by (lower is better)."""

    u: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    width_px: np.ndarray
    obj: np.ndarray
    cost: np.ndarray
    terms: dict[str, np.ndarray] = field(default_factory=dict)
    """What the cost is made of, one value per candidate and name (which explains a ranking)."""

    def __len__(self) -> int:
        return len(self.u)

    def grasp(self, index: int, confidence: float = 1.0) -> ImageGrasp:
        return ImageGrasp(float(self.u[index]), float(self.v[index]), float(self.theta[index]),
                          float(self.width_px[index]), confidence=confidence)

    def ranked(self, jitter: np.ndarray | None = None) -> np.ndarray:
        """Indices best first; ``jitter`` (one value per candidate) breaks near-ties."""
        return np.argsort(self.cost if jitter is None else self.cost + jitter, kind="stable")

    @classmethod
    def concatenate(cls, parts: list[Candidates]) -> Candidates:
        if not parts:
            empty = np.zeros(0)
            return cls(empty, empty, empty, empty, np.zeros(0, int), empty)
        u, v, theta, width_px, obj, cost = (np.concatenate([getattr(p, name) for p in parts])
                                            for name in ("u", "v", "theta", "width_px", "obj", "cost"))
        terms = {name: np.concatenate([p.terms[name] for p in parts]) for name in parts[0].terms}
        return cls(u, v, theta, width_px, obj, cost, terms)


def ground_truth_candidates(observation: Observation, jaws: JawGeometry, truth: GroundTruth,
                            space: CandidateSpace = CandidateSpace()) -> Candidates:
    """Every candidate of :class:`CandidateSpace` over the objects in view (the target only, if set)."""
    if truth.segmentation is None or truth.heights is None:
        raise PolicyError("ground-truth candidates need the truth's segmentation and heights; the harness "
                          "passes them to policies that declare needs_ground_truth")
    segmentation, heights = truth.segmentation, np.nan_to_num(truth.heights, nan=truth.floor_z)
    # Each object's pixels are looked up inside its bounding box: one pass over the image, not one per object.
    boxes = {k: box for k, box in enumerate(ndimage.find_objects(segmentation + 1)) if box is not None}
    pixels = {k: segmentation[box] == k for k, box in boxes.items()}
    objects = [truth.target] if truth.target is not None else list(boxes)
    tops = {k: float(np.percentile(heights[box][pixels[k]], 98)) for k, box in boxes.items()}
    highest = max(tops.values(), default=truth.floor_z)
    com_pixels = world_to_pixel(truth.centres_of_mass, observation.intrinsics, observation.camera_pose) \
        if len(truth.centres_of_mass) else np.zeros((0, 2))
    parts = []
    for k in objects:
        if k not in tops:
            continue
        metres_per_px = float(np.median(observation.depth[boxes[k]][pixels[k]])) / observation.intrinsics.fx
        if not math.isfinite(metres_per_px) or metres_per_px <= 0:
            metres_per_px = float(observation.camera_pose[2, 3] - tops[k]) / observation.intrinsics.fx
        rows, cols = np.nonzero(pixels[k])
        rows, cols = rows + boxes[k][0].start, cols + boxes[k][1].start
        found = _object_candidates(k, rows, cols, segmentation, heights, com_pixels[k], metres_per_px, jaws,
                                   truth.floor_z, space)
        if found is not None:
            found.cost += (highest - tops[k]) / 0.02  # in a pile, the objects on top first
            n = len(found)
            found.terms.update(below_top_m=np.full(n, highest - tops[k]), top_m=np.full(n, tops[k] - truth.floor_z),
                               support_m=np.full(n, _lowest(truth, k) - truth.floor_z),
                               area_m2=np.full(n, len(rows) * metres_per_px ** 2),
                               **_shape_terms(found, rows, cols, heights, tops[k]))
            found.cost += space.along_weight * _along_long_axis(found.terms)
            parts.append(found)
    return Candidates.concatenate(parts)


def _shape_terms(found: Candidates, rows: np.ndarray, cols: np.ndarray, heights: np.ndarray,
                 top: float) -> dict[str, np.ndarray]:
    """Where on its object each grasp lies: how far below the object's top its point is, how far the
    jaws close along the object's long axis in the image (0: across it), and how long the object is."""
    iu = np.clip(np.rint(found.u).astype(int), 0, heights.shape[1] - 1)
    iv = np.clip(np.rint(found.v).astype(int), 0, heights.shape[0] - 1)
    major, elongation = long_axis(rows, cols)
    return {"point_below_top_m": top - heights[iv, iu], "closing_along_major": closing_along(found.theta, major),
            "elongation": np.full(len(found), elongation)}


def long_axis(rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, float]:
    """An object's long axis in the image (a unit vector in u, v) and its elongation (long over short
    extent), from its pixels."""
    spread = np.cov(np.stack([cols, rows]).astype(float)) if len(rows) > 2 else np.eye(2)
    values, vectors = np.linalg.eigh(spread)
    return vectors[:, 1], math.sqrt(values[1] / max(values[0], 1e-9))


def closing_along(theta, major: np.ndarray):
    """How far jaws whose arrow points at image angle ``theta`` close along ``major``: 0 across, 1 along."""
    return np.abs(np.stack([np.cos(theta), -np.sin(theta)], -1) @ major)


ELONGATED = (1.0, 1.5)
"""Elongation (long over short extent in the image) at which closing along the object's axis starts to
cost, and at which it costs in full."""


def _along_long_axis(terms: dict[str, np.ndarray]) -> np.ndarray:
    """How far a candidate closes along its object's long axis (0 to 1), in proportion to how elongated the
    object is (:data:`ELONGATED`). In the oracle's rehearsals in piles, grasps on objects 1.3 times longer than
    wide or more succeeded in 97-99 % of 3,480 tries closing across the long axis and in 67-84 % of 1,739
    closing along it with the parallel jaw (98-99.5 % and 62-92 % with three fingers, of 2,493 and 1,036)."""
    low, full = ELONGATED
    return terms["closing_along_major"] * np.clip((terms["elongation"] - low) / (full - low), 0.0, 1.0)


def _lowest(truth: GroundTruth, k: int) -> float:
    """World z of object ``k``'s lowest collision point (NaN if the truth has no meshes)."""
    hulls = truth.collision_vertices
    return float(hulls[k][:, 2].min()) if k < len(hulls) and len(hulls[k]) else math.nan


def _object_candidates(k: int, rows: np.ndarray, cols: np.ndarray, segmentation: np.ndarray, heights: np.ndarray,
                       com_px: np.ndarray, mpp: float, jaws: JawGeometry, floor_z: float,
                       space: CandidateSpace) -> Candidates | None:
    """``rows``, ``cols``: the object's pixels, in row-major order."""
    if not len(rows):
        return None
    step = max(2, round(space.point_spacing_m / mpp))
    grid = (rows % step == 0) & (cols % step == 0)
    points = np.stack([cols[grid], rows[grid]], 1).astype(float)
    nearest = np.stack([cols, rows], 1)[np.argmin(np.hypot(cols - com_px[0], rows - com_px[1]))].astype(float)
    points = np.vstack([nearest, points])
    distance = np.hypot(*(points - com_px).T)
    keep = distance <= max(space.reach_from_com_m / mpp, float(distance.min()) + 2 * step)
    points = points[keep][np.argsort(distance[keep], kind="stable")[: space.points_per_object]]

    half_reach = math.ceil(jaws.max_opening / mpp / 2) + 2
    t = np.arange(-half_reach, half_reach + 1, dtype=float)
    angles = np.deg2rad(np.arange(0.0, 180.0, space.angle_step_deg))
    along = np.stack([np.cos(angles), -np.sin(angles)], 1)  # image direction of each angle
    normal = np.stack([np.sin(angles), np.cos(angles)], 1)
    # Lines beside the grasp line: the d1 jaw's half width, then the d2 jaw's (a curved object's ends).
    narrow, wide = jaws.d1 / 2 / mpp, jaws.d2 / 2 / mpp
    offsets = np.array([0.0, -narrow, narrow, -wide / 2, wide / 2, -wide, wide])
    # Sample positions (point, angle, line, t) -> pixel, one image axis at a time.
    height_px, width_px = segmentation.shape
    beside = offsets[None, :, None] * normal.T[:, :, None, None]  # (axis, angle, line, 1)
    su, sv = (np.rint((points[:, axis, None, None, None] + beside[axis]) + t * along[None, :, None, None, axis])
              .astype(np.int32) for axis in (0, 1))
    inside = (su >= 0) & (su < width_px) & (sv >= 0) & (sv < height_px)
    flat = np.where(inside, sv * width_px + su, 0)
    on_object = (segmentation.ravel()[flat] == k) & inside
    sample_heights = np.where(on_object, heights.ravel()[flat], -np.inf)
    point_heights = heights[points[:, 1].astype(int), points[:, 0].astype(int)]

    room = _room(segmentation, heights, k, floor_z, rows, cols, half_reach + math.ceil(jaws.d2 / mpp), mpp)
    centre = half_reach
    results = []
    for level, depth in enumerate(space.chord_depths_m):
        occupied = sample_heights >= (point_heights - depth)[:, None, None, None]
        # What each jaw must clear across its own width: the d1 jaw on the arrow's side, the d2 jaw opposite.
        (low_d1, high_d1), (low_d2, high_d2) = _chord(occupied, centre, lines=(3, len(offsets)))
        for flip in (0, 1):
            sign = 1.0 - 2.0 * flip
            low, high = (low_d2, high_d1) if flip == 0 else (low_d1, high_d2)
            chord = high - low + 1
            middle = (low + high) / 2
            u = points[:, None, 0] + middle * along[None, :, 0]
            v = points[:, None, 1] + middle * along[None, :, 1]
            offset = np.hypot(u - com_px[0], v - com_px[1]) * mpp
            theta = np.broadcast_to((angles + math.pi * flip)[None, :], u.shape) % (2 * math.pi)
            for extra in (0.0, space.wider_m):
                width = chord + 2 * space.jaw_gap_m / mpp + extra / mpp
                # Each jaw comes down pre-opened: its footprint's centre lies this far out from the grasp point.
                reach = width / 2 + (jaws.opening_margin + jaws.jaw_thickness) / 2 / mpp
                room_d1 = room.read(u + sign * along[None, :, 0] * reach, v + sign * along[None, :, 1] * reach)
                room_d2 = room.read(u - sign * along[None, :, 0] * reach, v - sign * along[None, :, 1] * reach)
                margin = np.minimum(room_d1 - math.hypot(jaws.d1, jaws.jaw_thickness) / 2,
                                    room_d2 - math.hypot(jaws.d2, jaws.jaw_thickness) / 2)
                # Straddling all the pads pass is safest: shallower chords and wider openings come after.
                cost = (space.centre_weight * offset / 0.01 + 0.3 * width * mpp / 0.01
                        - np.clip(margin, -0.03, 0.01) / 0.005 + level + 0.5 * (extra > 0))
                fits = (width * mpp <= jaws.max_opening) & (chord > 0)
                n = int(fits.sum())
                terms = {"offset_m": offset[fits], "width_m": width[fits] * mpp, "margin_d1_m": room_d1[fits],
                         "margin_d2_m": room_d2[fits], "margin_m": margin[fits], "level": np.full(n, float(level)),
                         "wider": np.full(n, float(extra > 0)),
                         "chord_m": np.broadcast_to(chord * mpp, u.shape)[fits]}
                results.append(Candidates(u[fits], v[fits], theta[fits], width[fits], np.full(n, k), cost[fits],
                                          terms))
    return Candidates.concatenate(results)


def _chord(occupied: np.ndarray, centre: int, lines: tuple[int, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(point, angle) extents, in samples from the point, of what the jaws must straddle: the run of
    occupied samples through the point on the centre line, widened by whatever of the side lines
    touches it (one sample of gap allowed). One extent for each count of ``lines`` (the first side
    lines are the narrow jaw's, all of them the wide jaw's)."""
    line = occupied[:, :, 0]
    n = line.shape[-1]
    stop = np.zeros((*line.shape[:2], 1), bool)  # the first empty sample is found even on a full line
    right = np.argmin(np.concatenate([line[..., centre:], stop], -1), -1) - 1
    left = np.argmin(np.concatenate([line[..., :centre + 1][..., ::-1], stop], -1), -1) - 1
    low, high = (-left).astype(float), right.astype(float)
    index = np.arange(n) - centre
    extents = []
    for side in range(1, max(lines)):
        near = occupied[:, :, side] & (index >= low[..., None] - 2) & (index <= high[..., None] + 2)
        any_near = near.any(-1)
        first, last = np.argmax(near, -1) - centre, n - 1 - np.argmax(near[..., ::-1], -1) - centre
        low = np.where(any_near, np.minimum(low, first), low)
        high = np.where(any_near, np.maximum(high, last), high)
        if side + 1 in lines:
            extents.append((low, high))
    return extents


@dataclass(frozen=True)
class _Room:
    """Distance from a pixel to the nearest thing a jaw could hit, in metres: measured over ``distance``
    (the image's rows ``top`` onwards, columns ``left`` onwards), ``far`` farther out, none outside the
    image."""

    distance: np.ndarray
    top: int
    left: int
    image_shape: tuple[int, int]
    far: float

    def read(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        iu, iv = np.rint(u).astype(int), np.rint(v).astype(int)
        rows, cols = iv - self.top, iu - self.left
        within = (rows >= 0) & (rows < self.distance.shape[0]) & (cols >= 0) & (cols < self.distance.shape[1])
        inside = (iu >= 0) & (iu < self.image_shape[1]) & (iv >= 0) & (iv < self.image_shape[0])
        measured = self.distance[np.where(within, rows, 0), np.where(within, cols, 0)]
        return np.where(within, measured, np.where(inside, self.far, 0.0))


def _room(segmentation: np.ndarray, heights: np.ndarray, k: int, floor_z: float, rows: np.ndarray, cols: np.ndarray,
          margin: int, metres_per_px: float) -> _Room:
    """The room around object ``k``: the distance to another object or the bin's walls (anything but
    object ``k`` standing clear of the floor).

    Measured within ``margin`` pixels of the object's pixels (``rows``, ``cols``): farther out a jaw's
    room is more than the cost counts (a jaw never lands more than its opening and its own width away).
    """
    height, width = segmentation.shape
    r0, r1 = max(0, int(rows.min()) - margin), min(height, int(rows.max()) + margin + 1)
    c0, c1 = max(0, int(cols.min()) - margin), min(width, int(cols.max()) + margin + 1)
    obstacle = (segmentation[r0:r1, c0:c1] != k) & (heights[r0:r1, c0:c1] > floor_z + 0.01)
    far = FAR_PX * metres_per_px
    distance = ndimage.distance_transform_edt(~obstacle) * metres_per_px if obstacle.any() \
        else np.full(obstacle.shape, far)
    return _Room(distance, r0, c0, (height, width), far)


FAR_PX = 1e3
"""The room read where nothing was measured (pixels): more than any cost counts."""


BLOCKED_COST = 100.0
"""Added to a candidate like one just blocked here: tried only when nothing else converts."""
FAILED_OBJECT_COST = 10.0
"""Added to every candidate on an object that failed where it still lies, per failure: as much as lying
20 cm lower in the pile, so the other objects come first."""
FAILED_GRASP_COST = 30.0
"""Added again to a candidate like the failed grasp itself: on that object, another grasp first."""
STILL_M = 0.03
"""An object whose centre of mass has moved less than this since a grasp on it failed lies as it did."""


def deep_first(converted: Iterator[tuple[int, float]]) -> Iterator[int]:
    """The candidates in their order; those whose TCP would not come down below their grasp point's
    surface are held back until the others run out, or until :data:`SHALLOW_HELD` are (then all in order)."""
    held: list[int] = []
    for index, below in converted:
        if below > SHALLOW_BELOW_M:
            yield index
            continue
        held.append(index)
        if len(held) == SHALLOW_HELD:
            break
    yield from held
    yield from (index for index, _ in converted)


def turn(a, b):
    """The angle between two arrows (radians, 0 to pi); arrays or numbers."""
    return np.abs((np.asarray(a) - b + math.pi) % (2 * math.pi) - math.pi)


def near(found: Candidates, grasps: tuple[ImageGrasp, ...], radius_px: float = 10.0,
         angle_deg: float = 25.0) -> np.ndarray:
    """Candidates within ``radius_px`` of one of ``grasps`` and within ``angle_deg`` of its arrow: the same
    hand, coming down on the same thing."""
    close = np.zeros(len(found), bool)
    for grasp in grasps:
        close |= ((np.hypot(found.u - grasp.u, found.v - grasp.v) <= radius_px)
                  & (turn(found.theta, grasp.theta) <= math.radians(angle_deg)))
    return close


LEVEL_TILT_DEG = 30.0
"""A failed grasp's arrow, carried with its object, that tilts more than this is no top-down grasp any more."""
SURFACE_M = 0.015
"""A failed grasp's point, carried with its object, is on the surface seen if within this of it."""


def moved_grasp(failure: FailedGrasp, truth: GroundTruth, observation: Observation, k: int) -> ImageGrasp | None:
    """The failed grasp as the same grasp on object ``k`` where it lies now (its frame, the failure's
    ``in_object``), in the image; None where that is not known or is no top-down grasp any more (the
    object turned over: its point hidden, or its arrow no longer level)."""
    if len(failure.in_object) != 6 or truth.rotations is None or truth.heights is None or truth.segmentation is None:
        return None
    rotation, centre = truth.rotations[k], truth.centres_of_mass[k]
    point = rotation @ np.asarray(failure.in_object[:3]) + centre
    arrow = rotation @ np.asarray(failure.in_object[3:])
    level = math.hypot(arrow[0], arrow[1])
    if level < math.cos(math.radians(LEVEL_TILT_DEG)) * np.linalg.norm(arrow):
        return None
    ahead = point + 0.03 * np.array([arrow[0], arrow[1], 0.0]) / level
    (u, v), (u2, v2) = world_to_pixel(np.stack([point, ahead]), observation.intrinsics, observation.camera_pose)
    row, col = round(float(v)), round(float(u))
    height, width = truth.segmentation.shape
    if not (0 <= row < height and 0 <= col < width) or truth.segmentation[row, col] != k \
            or not abs(truth.heights[row, col] - point[2]) <= SURFACE_M:
        return None
    return ImageGrasp(float(u), float(v), math.atan2(-(v2 - v), u2 - u) % (2 * math.pi), failure.grasp.width_px)


def failure_cost(found: Candidates, truth: GroundTruth, observation: Observation) -> np.ndarray:
    """What the set's failed grasps (the truth's ``failed``) add to each candidate: physics alone saw
    why they failed. An object that lies as it did then (:data:`STILL_M`) likely fails again the same
    way (a pear that slips from the jaws, dropped back where it lay); one that has moved since (fallen
    back elsewhere, pushed) likely fails again from the same grasp on it (:func:`moved_grasp`)."""
    cost = np.zeros(len(found))
    for failure in truth.failed:
        if failure.object not in truth.names:
            continue
        k = truth.names.index(failure.object)
        on = found.obj == k
        if np.linalg.norm(truth.centres_of_mass[k] - np.asarray(failure.centre_of_mass)) <= STILL_M:
            cost[on] += FAILED_OBJECT_COST
            cost[on & near(found, (failure.grasp,))] += FAILED_GRASP_COST
        elif (same := moved_grasp(failure, truth, observation, k)) is not None:
            cost[on & near(found, (same,))] += FAILED_GRASP_COST
    return cost


def _load_score(score: str) -> SuccessScore | None:
    """``learned``: the shipped success score; ``geometric``: none; else a score file's path."""
    if score == "geometric":
        return None
    path = DEFAULT_PATH if score == "learned" else Path(score)
    try:
        return SuccessScore.load(path)
    except (OSError, ValueError, KeyError) as exc:
        raise PolicyError(f"cannot read the oracle's success score {path}: {exc}; score= takes learned, "
                          "geometric or a score file's path") from exc


class OraclePolicy(Policy):
    name = "oracle"
    needs_ground_truth = True
    inputs = "ground truth (segmentation, heights, centres of mass)"

    screen_batch = 64
    """The most candidates screened with the harness's conversion at a time. Batches grow from one to
    this, since the first candidates are the likeliest to pass and every candidate that passes eq. 11
    costs a full conversion."""

    def __init__(self, angle_step_deg: float = 15.0, jitter: float = 1.0, centre_weight: float = 1.0,
                 score: str = "learned", rerank: int = 8, score_jitter: float = 0.5, along_weight: float = 3.0) -> None:
        numbers = {option: float(value) for option, value in (
            ("angle_step_deg", angle_step_deg), ("jitter", jitter), ("centre_weight", centre_weight),
            ("score_jitter", score_jitter), ("along_weight", along_weight))}
        for option, value in numbers.items():
            if not math.isfinite(value):
                raise PolicyError(f"{option} must be a finite number, got {value}")
        if not 0 < numbers["angle_step_deg"] <= 180:
            raise PolicyError(f"angle_step_deg must be more than 0 and at most 180 degrees, got {angle_step_deg}")
        self.space = CandidateSpace(angle_step_deg=numbers["angle_step_deg"], centre_weight=numbers["centre_weight"],
                                    along_weight=numbers["along_weight"])
        self.jitter = numbers["jitter"]
        """Random cost added to each candidate (1.0: as much as a centimetre further from the centre of mass)."""
        self.score = _load_score(str(score))
        """The success score that re-orders the first executable candidates (None: the cost's order alone)."""
        self.rerank = int(rerank)
        if self.rerank < 1:
            raise PolicyError(f"rerank must be at least 1, got {rerank}")
        self.score_jitter = numbers["score_jitter"]
        """Random log-odds added to each score, so that a grasp that failed is not repeated unchanged."""

    def provenance(self) -> Provenance:
        if self.score is None:
            return Provenance(settings={"score": "geometric"})
        return Provenance(str(self.score.path), self.score.sha256,
                          settings={"score": "learned", "rerank": self.rerank, "score_jitter": self.score_jitter,
                                    "score_fitted_on": self.score.card.get("fitted_on", "")})

    def candidates(self, observation: Observation, jaws: JawGeometry, ground_truth: GroundTruth | None,
                   space: CandidateSpace | None = None) -> tuple[Candidates, np.ndarray]:
        """The candidates of ``space`` (by default :attr:`space`) and their order, best first."""
        if ground_truth is None:
            raise PolicyError("the oracle needs ground truth; the harness passes it to policies that declare "
                              "needs_ground_truth")
        found = ground_truth_candidates(observation, jaws, ground_truth, space or self.space)
        found.cost[near(found, ground_truth.blocked)] += BLOCKED_COST
        found.cost += failure_cost(found, ground_truth, observation)
        return found, found.ranked(self.rng.uniform(0.0, self.jitter, len(found)))

    def converted(self, found: Candidates, order: np.ndarray,
                  ground_truth: GroundTruth) -> Iterator[tuple[int, float]]:
        """(candidate, how far below its grasp point's surface its TCP comes down; inf: not told) for each
        candidate the harness's conversion would execute, in ``order``, screened a batch at a time (so that
        the best are found without converting every candidate)."""
        assert ground_truth.screen is not None
        start, size = 0, 1
        while start < len(order):
            batch = order[start:start + size]
            grasps = [found.grasp(int(i)) for i in batch]
            if ground_truth.descent is not None:
                below = ground_truth.descent(grasps)
                passed = np.isfinite(below)
                yield from zip(batch[passed].tolist(), below[passed].tolist(), strict=True)
            else:
                yield from ((i, math.inf) for i in batch[ground_truth.screen(grasps)].tolist())
            start, size = start + size, min(2 * size, self.screen_batch)

    def executable(self, found: Candidates, order: np.ndarray, ground_truth: GroundTruth) -> Iterator[int]:
        """The executable candidates best first: in a pile, the first :attr:`rerank` of the cost's order
        sorted by the success score (which reads how far each comes down), then the rest in the cost's
        order, shallow ones last (:func:`deep_first`). With a target named (one object alone) the cost's
        order stands: the score was fitted to piles only."""
        converted = self.converted(found, order, ground_truth)
        if self.score is not None and ground_truth.target is None:
            first = list(itertools.islice(converted, self.rerank))
            if first:
                index = np.array([i for i, _ in first], int)
                terms = {name: values[index] for name, values in found.terms.items()}
                logit = self.score({**terms, "descent_m": np.array([below for _, below in first])})
                logit = logit + self.rng.uniform(0.0, self.score_jitter, len(first))
                yield from index[np.argsort(-logit, kind="stable")].tolist()
        yield from deep_first(converted)

    def options(self, observation: Observation, jaws: JawGeometry,
                ground_truth: GroundTruth) -> Iterator[tuple[Candidates, int]]:
        """The executable candidates best first (:meth:`executable`), each with the candidates it indexes.
        Where none lies within :attr:`CandidateSpace.reach_from_com_m` of its object's centre of mass,
        the same over the objects' far points too (:data:`FAR_POINTS_PER_OBJECT`): in a pile that leaves
        no room beside any object's middle, a long object's ends may still have it."""
        far = replace(self.space, reach_from_com_m=math.inf, points_per_object=FAR_POINTS_PER_OBJECT)
        for space in (self.space, far):
            found, order = self.candidates(observation, jaws, ground_truth, space)
            offered = False
            for index in self.executable(found, order, ground_truth):
                offered = True
                yield found, index
            if offered:
                return

    def plan(self, observation: Observation, jaws: JawGeometry,
             ground_truth: GroundTruth | None = None) -> list[ImageGrasp]:
        """The best candidate that the harness's conversion would execute (all of them, best first, when
        the truth carries no conversion to ask)."""
        if ground_truth is not None and ground_truth.screen is not None:
            best = next(self.options(observation, jaws, ground_truth), None)
            return [best[0].grasp(best[1], 1.0)] if best is not None else []
        found, order = self.candidates(observation, jaws, ground_truth)
        confidence = np.linspace(1.0, 0.51, max(len(order), 1))
        return [found.grasp(int(i), float(c)) for i, c in zip(order, confidence, strict=False)]
