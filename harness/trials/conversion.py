"""From an image-plane grasp to a top-down grasp in the world: pure geometry, no simulator.

Every representation (OAR, triangle, rectangle) converts to an :class:`ImageGrasp`; this
module turns it into a :class:`WorldGrasp` with paper A's eq. 11 check and a grasp depth
found by stepping the jaws down the depth image, or says why it cannot.

Image angles: ``theta`` is measured from the image's +u axis (right) toward image up
(-v), counter-clockwise as the image is shown, and the arrow points from the grasp point
toward the d1 jaw (the three-fingered hand's single finger).
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from harness.contract import (
    HandPart,
    ImageGrasp,
    JawGeometry,
    Observation,
    WorldGrasp,
    pixel_to_camera_point,
    surface_heights,
    transform_points,
    world_to_pixel,
)


@dataclass(frozen=True)
class ConversionSettings:
    jaw_clearance_m: float = 0.005
    """D_th of eq. 11: each jaw must land at least this much below the grasp point."""
    depth_step_m: float = 0.003
    max_descent_m: float = 0.03
    floor_margin_m: float = 0.003
    """Pads stop this far above the platform."""


@dataclass
class Conversion:
    """A converted grasp, or the reason it was refused, with the eq. 11 heights."""

    grasp: WorldGrasp | None
    reason: str = ""
    heights: dict[str, float] = field(default_factory=dict)
    unobstructed_depth: float = -math.inf
    """The TCP height the stepped descent reaches where nothing is in the way: the full descent, or as low
    as the floor lets the pads go (-inf: not known, so every stop counts as made by something)."""

    @property
    def ok(self) -> bool:
        return self.grasp is not None

    def shallow(self, within_m: float) -> bool:
        """Whether something other than the floor stopped the hand's descent within ``within_m`` below the
        grasp point's surface: its pads would pinch only what lies above that."""
        grasp = self.grasp
        return (grasp is not None and grasp.depth >= grasp.point[2] - within_m
                and grasp.depth > self.unobstructed_depth + UNOBSTRUCTED_SLACK_M)


UNOBSTRUCTED_SLACK_M = 1e-4
"""A descent that ends this close to the unobstructed one was not stopped by anything (rounding)."""


def _median_depth(depth: np.ndarray, u: float, v: float, radius: int = 2) -> float:
    height, width = depth.shape
    iu, iv = int(np.rint(u)), int(np.rint(v))
    window = depth[max(0, iv - radius):min(height, iv + radius + 1), max(0, iu - radius):min(width, iu + radius + 1)]
    valid = window[(window > 0) & np.isfinite(window)]
    return float(np.median(valid)) if valid.size else float("nan")


def _world_point(observation: Observation, u: float, v: float, depth: float) -> np.ndarray:
    return transform_points(observation.camera_pose, pixel_to_camera_point(u, v, depth, observation.intrinsics))


def _footprint_top(observation: Observation, heights: np.ndarray, centre: np.ndarray, axis: np.ndarray,
                   along_px: float, across_px: float) -> float:
    """Highest surface inside a jaw's rectangular footprint in the image, sampled on a grid about a pixel
    apart: every 2 x 2 pixel patch inside it is seen, a lone pixel may fall between two samples."""
    along = _unit_samples(max(2, int(along_px) + 1)) * along_px
    across = _unit_samples(max(2, int(across_px) + 1)) * across_px
    # One image axis at a time: a few hundred points, thousands of times a set.
    cols = (centre[0] + (along * axis[0])[:, None]) + (across * -axis[1])[None, :]
    rows = (centre[1] + (along * axis[1])[:, None]) + (across * axis[0])[None, :]
    height, width = heights.shape
    if not (cols.min() >= 0 and cols.max() <= width - 1 and rows.min() >= 0 and rows.max() <= height - 1):
        return math.inf
    return float(np.nanmax(heights[np.round(rows).astype(int), np.round(cols).astype(int)]))


@functools.lru_cache(maxsize=256)
def _unit_samples(count: int) -> np.ndarray:
    """``count`` points spread evenly over [-0.5, 0.5] (read-only: shared by every footprint of that size)."""
    samples = np.linspace(-0.5, 0.5, count)
    samples.flags.writeable = False
    return samples


def _coarse_cells_at(part: HandPart, opening: float) -> np.ndarray:
    """A part's cells at a pad gap on the :data:`PART_CELL_M` grid (the union of its two tabulated gaps)."""
    return np.vstack([_coarse_row(part, row) for row in sorted(set(part.rows_at(opening)))])


@functools.lru_cache(maxsize=128)
def _coarse_row(part: HandPart, row: int) -> np.ndarray:
    """One tabulated gap's cells on the grid; kept for the hands in use (about 60 rows a hand)."""
    cells = part.cells[row]
    return _coarse_cells(cells[np.isfinite(cells[:, 2])], PART_CELL_M)


def _coarse_cells(cells: np.ndarray, size: float) -> np.ndarray:
    """A part's cells merged onto a coarser grid, each keeping the lowest point under it."""
    keys = np.floor(cells[:, :2] / size).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    low = np.full(len(first), np.inf)
    np.minimum.at(low, inverse.ravel(), cells[:, 2])
    return np.column_stack([(keys[first] + 0.5) * size, low])


def _part_lowest_tcp(cells: np.ndarray, observation: Observation, heights: np.ndarray, centre: np.ndarray,
                     yaw: float, tcp_range: tuple[float, float], step: float) -> float:
    """Lowest TCP height in ``tcp_range`` at which no cell of a hand part is below a surface: -inf where
    every height in the range is free, the range's upper end plus a step where even that one is not.

    Each cell is looked for where it really is: the world point under the cell at each TCP height in
    the range is projected into the image, and it is taken as occupied where the surface seen along
    that ray is at or above it (something there, or something over it that hides it). Scaling the
    cell's offset by the grasp's own depth instead puts a tall thing's top where it is not: seen from
    above the bin's centre, such a top lies farther out in the image (an 8 cm wall's, at the bin's edge,
    by about 20 pixels), and the parallel jaw's frozen finger 3 came down on walls the image showed clear.
    """
    if not len(cells):
        return -math.inf
    low, high = tcp_range
    levels = low + step * np.arange(max(1, math.ceil((high - low) / step)) + 1)  # TCP heights, ascending
    along, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    xy = centre + cells[:, :2] @ np.stack([along, left])
    z = cells[:, 2][:, None] + levels[None, :]  # (cells, levels): where each cell's lowest point would be
    points = np.concatenate([np.broadcast_to(xy[:, None, :], (*z.shape, 2)), z[..., None]], -1)
    pixels = np.rint(world_to_pixel(points, observation.intrinsics, observation.camera_pose)).astype(int)
    rows, cols = heights.shape
    inside = (pixels[..., 0] >= 0) & (pixels[..., 0] < cols) & (pixels[..., 1] >= 0) & (pixels[..., 1] < rows)
    seen = heights[np.clip(pixels[..., 1], 0, rows - 1), np.clip(pixels[..., 0], 0, cols - 1)]
    occupied = ~inside | (seen >= z - 1e-4)  # off the image: unknown, so taken as occupied
    if not occupied.any():
        return -math.inf
    # The highest occupied level of each cell; the surface is at most the height seen there, and lies
    # below the next level (which is free, or not the highest).
    top = np.where(occupied, np.arange(len(levels))[None, :], -1).max(axis=1)
    hit = top >= 0
    k = top[hit]
    above = np.where(k + 1 < len(levels), levels[np.minimum(k + 1, len(levels) - 1)], high + step)
    surface_tcp = np.minimum(np.where(inside[hit, k], seen[hit, k] - cells[hit, 2], np.inf), above)
    return float(surface_tcp.max())


def _pads_lowest_tcp(pads: tuple[HandPart, ...], opening: float, observation: Observation, heights: np.ndarray,
                     centre: np.ndarray, yaw: float, grasp_z: float) -> float:
    """Lowest TCP height at which no cell of a holding pad is below the surface under it (-inf: no pads).

    The pads come down beside the grasped object, where a ray to a low point is often hidden by the
    object's own side: looked for where they really are at each height (:func:`_part_lowest_tcp`), they
    would take that shadow for something under them. They are read as the footprints are, at the grasp
    point's height, where the object's top edge lies in the image where it is.
    """
    if not pads:
        return -math.inf
    cells = _pad_cells(pads, tuple(pad.rows_at(opening) for pad in pads))
    along, left = np.array([math.cos(yaw), math.sin(yaw)]), np.array([-math.sin(yaw), math.cos(yaw)])
    points = np.column_stack([centre + cells[:, :2] @ np.stack([along, left]), np.full(len(cells), grasp_z)])
    pixels = np.rint(world_to_pixel(points, observation.intrinsics, observation.camera_pose)).astype(int)
    rows, cols = heights.shape
    if not ((pixels[:, 0] >= 0) & (pixels[:, 0] < cols) & (pixels[:, 1] >= 0) & (pixels[:, 1] < rows)).all():
        return math.inf
    return float(np.max(heights[pixels[:, 1], pixels[:, 0]] - cells[:, 2]))


@functools.lru_cache(maxsize=128)
def _pad_cells(pads: tuple[HandPart, ...], rows: tuple[tuple[int, int], ...]) -> np.ndarray:
    """Every pad's cells at the tabulated gaps ``rows`` (each pad's :meth:`HandPart.at`), stacked once."""
    cells = np.vstack([pad.cells[list(row)].reshape(-1, 3) for pad, row in zip(pads, rows, strict=True)])
    return cells[np.isfinite(cells[:, 2])]


PART_CELL_M = 0.003
"""The grid a hand part's cells are merged onto for its check (the hands tabulate them at 1.5 mm)."""
PART_LEVEL_STEP_M = 0.006
"""TCP heights a hand part is looked for at: a flat top is found exactly, a slope within a step."""


def eq11_screen(grasps: list[ImageGrasp], observation: Observation, floor_z: float,
                settings: ConversionSettings = ConversionSettings(), heights: np.ndarray | None = None,
                jaws: JawGeometry | None = None) -> np.ndarray:
    """Eq. 11 for many candidates at once: False where :func:`image_to_world` is sure to refuse.

    The same quantities (the median depth around the grasp point, the surface under each jaw's
    centre), vectorised, with 1e-9 m of slack so that rounding never refuses a grasp that the
    one-by-one check would pass. With ``jaws``, also the hand's opening and a few of the samples each
    jaw's footprint reads (:func:`_footprints_clear`): nine in ten of a pile's candidates that pass eq. 11
    have a footprint blocked at the grasp point's height. True says only that the rest is still to check.
    """
    if not grasps:
        return np.zeros(0, bool)
    heights = surface_heights(observation) if heights is None else heights
    intrinsics, depth = observation.intrinsics, observation.depth
    u, v, theta, width = np.array([(g.u, g.v, g.theta, g.width_px) for g in grasps], dtype=float).T
    possible = np.isfinite(u) & np.isfinite(v) & np.isfinite(theta) & np.isfinite(width) & (width > 0)
    possible &= (u >= 0) & (u <= intrinsics.width - 1) & (v >= 0) & (v <= intrinsics.height - 1)
    u, v, theta, width = (np.where(possible, x, 0.0) for x in (u, v, theta, width))
    offsets = np.arange(-2, 3)  # _median_depth's window, cut at the image's edges
    rows = (np.rint(v).astype(int)[:, None] + offsets)[:, :, None]
    cols = (np.rint(u).astype(int)[:, None] + offsets)[:, None, :]
    inside = (rows >= 0) & (rows < depth.shape[0]) & (cols >= 0) & (cols < depth.shape[1])
    windows = depth[np.clip(rows, 0, depth.shape[0] - 1), np.clip(cols, 0, depth.shape[1] - 1)]  # a copy
    windows[~inside | ~(windows > 0) | ~np.isfinite(windows)] = np.nan
    windows = windows.reshape(len(u), -1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows: no depth, refused below
        point_depth = np.nanmedian(windows, axis=1)
    row = observation.camera_pose[2]
    point_z = (row[0] * (u - intrinsics.cx) / intrinsics.fx + row[1] * (v - intrinsics.cy) / intrinsics.fy
               + row[2]) * point_depth + row[3]
    possible &= np.isfinite(point_z)
    d_xy = point_z - floor_z
    for sign in (1.0, -1.0):  # the d1 jaw, then the d2 jaw, as image_to_world places them
        ju = np.rint(u + sign * width / 2 * np.cos(theta))
        jv = np.rint(v - sign * width / 2 * np.sin(theta))
        inside = (ju >= 0) & (ju < intrinsics.width) & (jv >= 0) & (jv < intrinsics.height)
        jaw = heights[np.where(inside, jv, 0).astype(int), np.where(inside, ju, 0).astype(int)] - floor_z
        possible &= inside & (d_xy - jaw >= settings.jaw_clearance_m - 1e-9)
    if jaws is not None:
        kept = np.flatnonzero(possible)
        sizes = [grasps[i].jaw_sizes_px for i in kept.tolist()]
        possible[kept] = _footprints_clear(observation, heights, jaws, floor_z, settings, u[kept], v[kept],
                                           theta[kept], width[kept], point_depth[kept], point_z[kept], sizes)
    return possible


FOOTPRINT_SCREEN_SAMPLES = 5
"""How many of a footprint's samples along each of its sides the screen reads (the ends and between)."""


def _footprints_clear(observation: Observation, heights: np.ndarray, jaws: JawGeometry, floor_z: float,
                      settings: ConversionSettings, u: np.ndarray, v: np.ndarray, theta: np.ndarray,
                      width_px: np.ndarray, depth: np.ndarray, point_z: np.ndarray,
                      sizes: list[tuple[float, float] | None]) -> np.ndarray:
    """False where :func:`image_to_world` refuses for the opening, or where a subset of the samples each
    jaw's footprint reads (the same points, :func:`_footprint_top`) already stands too high for the hand
    at the grasp point's height: what a subset sees, the whole footprint sees."""
    intrinsics, pose = observation.intrinsics, observation.camera_pose
    cos = np.fromiter(map(math.cos, theta.tolist()), float, len(theta))  # math's, as image_to_world's
    sin = np.fromiter(map(math.sin, theta.tolist()), float, len(theta))
    half = width_px / 2
    jaw1, jaw2 = (np.stack([u + half * cos, v + half * -sin], 1), np.stack([u - half * cos, v - half * -sin], 1))

    def world_xy(pixels: np.ndarray) -> np.ndarray:
        camera = np.stack([(pixels[:, 0] - intrinsics.cx) * depth / intrinsics.fx,
                           (pixels[:, 1] - intrinsics.cy) * depth / intrinsics.fy, depth], 1)
        return (camera @ pose[:3, :3].T + pose[:3, 3])[:, :2]

    width = np.linalg.norm(world_xy(jaw1) - world_xy(jaw2), axis=1)
    clear = width <= jaws.max_opening + 1e-9
    metres_per_px = depth / intrinsics.fx
    thickness_px = jaws.jaw_thickness / metres_per_px
    opening = np.minimum(width + jaws.opening_margin, jaws.max_opening)
    outward = (opening - width) / 2 / metres_per_px + thickness_px / 2
    axis = np.stack([cos, -sin], 1)
    given = np.array([size if size is not None else (np.nan, np.nan) for size in sizes], float).reshape(-1, 2)
    jaw_px = np.where(np.isnan(given), np.array([jaws.d1, jaws.d2]) / metres_per_px[:, None], given)
    tcp_z = np.maximum(point_z, floor_z + jaws.reach_below_tcp + settings.floor_margin_m)
    limit = tcp_z - jaws.reach_below_tcp - settings.floor_margin_m + 1e-4 + 1e-9  # as image_to_world's free()
    rows_n, cols_n = heights.shape
    for centres, across_px in ((jaw1 + axis * outward[:, None], jaw_px[:, 0]), (jaw2 - axis * outward[:, None],
                                                                                jaw_px[:, 1])):
        counts = np.stack([np.maximum(2, thickness_px.astype(int) + 1), np.maximum(2, across_px.astype(int) + 1)], 1)
        for n_along, n_across in np.unique(counts[clear], axis=0).tolist():
            group = np.flatnonzero(clear & (counts[:, 0] == n_along) & (counts[:, 1] == n_across))
            along = _unit_samples(n_along)[_spread(n_along)][None, :, None] * thickness_px[group, None, None]
            across = _unit_samples(n_across)[_spread(n_across)][None, None, :] * across_px[group, None, None]
            a = axis[group]
            cols = (centres[group, 0, None, None] + along * a[:, 0, None, None]) + across * -a[:, 1, None, None]
            rows = (centres[group, 1, None, None] + along * a[:, 1, None, None]) + across * a[:, 0, None, None]
            inside = ((cols >= 0) & (cols <= cols_n - 1) & (rows >= 0) & (rows <= rows_n - 1)).all(axis=(1, 2))
            seen = heights[np.clip(np.round(rows), 0, rows_n - 1).astype(int), np.clip(np.round(cols), 0, cols_n - 1)
                           .astype(int)]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN samples: the full footprint decides
                top = np.nanmax(seen, axis=(1, 2))
            clear[group] = inside & ~(top > limit[group])
    return clear


@functools.lru_cache(maxsize=256)
def _spread(count: int) -> np.ndarray:
    """Indices of :data:`FOOTPRINT_SCREEN_SAMPLES` of ``count`` samples, the first and last among them."""
    return np.unique(np.linspace(0, count - 1, min(count, FOOTPRINT_SCREEN_SAMPLES)).round().astype(int))


def image_to_world(
    grasp: ImageGrasp,
    observation: Observation,
    jaws: JawGeometry,
    floor_z: float,
    settings: ConversionSettings = ConversionSettings(),
    heights: np.ndarray | None = None,
) -> Conversion:
    """Convert an image-plane grasp; refusals name the check that failed.

    ``heights`` (from :func:`surface_heights`) may be passed in when many candidates are
    converted against the same observation.
    """
    numbers = (grasp.u, grasp.v, grasp.theta, grasp.width_px)
    if not all(math.isfinite(x) for x in numbers):
        return Conversion(None, f"not a number in the grasp {numbers}")
    intrinsics = observation.intrinsics
    if not (0 <= grasp.u <= intrinsics.width - 1 and 0 <= grasp.v <= intrinsics.height - 1):
        return Conversion(None, f"grasp point ({grasp.u:.1f}, {grasp.v:.1f}) is outside the "
                                f"{intrinsics.width}x{intrinsics.height} image")
    if grasp.width_px <= 0:
        return Conversion(None, f"grasp width {grasp.width_px} px is not positive")
    depth = _median_depth(observation.depth, grasp.u, grasp.v)
    if not math.isfinite(depth):
        return Conversion(None, "no depth at the grasp point")
    point = _world_point(observation, grasp.u, grasp.v, depth)
    axis = np.array([math.cos(grasp.theta), -math.sin(grasp.theta)])
    half = grasp.width_px / 2
    jaw1_px, jaw2_px = np.array([grasp.u, grasp.v]) + half * axis, np.array([grasp.u, grasp.v]) - half * axis
    jaw1_world = _world_point(observation, jaw1_px[0], jaw1_px[1], depth)
    jaw2_world = _world_point(observation, jaw2_px[0], jaw2_px[1], depth)
    width = float(np.linalg.norm((jaw1_world - jaw2_world)[:2]))
    direction = jaw1_world - jaw2_world
    yaw = float(math.atan2(direction[1], direction[0]) % (2 * math.pi))
    centre = (jaw1_world + jaw2_world) / 2
    if width > jaws.max_opening:
        return Conversion(None, f"grasp width {width * 1000:.0f} mm is more than the gripper opens "
                                f"({jaws.max_opening * 1000:.0f} mm)")

    heights = surface_heights(observation) if heights is None else heights
    metres_per_px = depth / intrinsics.fx
    d_xy = point[2] - floor_z
    record = {"D_xy": d_xy}
    for name, jaw_px in (("D_1", jaw1_px), ("D_2", jaw2_px)):
        iu, iv = int(np.rint(jaw_px[0])), int(np.rint(jaw_px[1]))
        if not (0 <= iu < intrinsics.width and 0 <= iv < intrinsics.height):
            return Conversion(None, f"jaw {name[-1]} falls outside the image", record)
        jaw_height = heights[iv, iu]
        record[name] = float(jaw_height - floor_z)
        if not d_xy - record[name] >= settings.jaw_clearance_m:
            return Conversion(
                None,
                f"eq. 11: jaw {name[-1]} lands {1000 * (d_xy - record[name]):.1f} mm below the grasp point, "
                f"less than D_th = {settings.jaw_clearance_m * 1000:.0f} mm",
                record,
            )

    if grasp.jaw_sizes_px is not None:
        d1_px, d2_px = grasp.jaw_sizes_px
    else:
        d1_px, d2_px = jaws.d1 / metres_per_px, jaws.d2 / metres_per_px
    thickness_px = jaws.jaw_thickness / metres_per_px
    # The jaws come down pre-opened by the margin, so each footprint starts that far outside its jaw centre.
    opening = min(width + jaws.opening_margin, jaws.max_opening)
    outward = (opening - width) / 2 / metres_per_px + thickness_px / 2
    tops = [_footprint_top(observation, heights, jaw1_px + axis * outward, axis, thickness_px, d1_px),
            _footprint_top(observation, heights, jaw2_px - axis * outward, axis, thickness_px, d2_px)]
    record["footprint_top_1"], record["footprint_top_2"] = tops[0] - floor_z, tops[1] - floor_z
    lowest = floor_z + jaws.reach_below_tcp + settings.floor_margin_m
    pads_tcp = -math.inf  # until the footprints are free: the commonest refusal, and the pads cost the most

    def free(tcp_z: float) -> bool:
        # 0.1 mm of slack: the floor's own depth pixels are the footprint's top in free space.
        return (tcp_z - jaws.reach_below_tcp >= max(tops) + settings.floor_margin_m - 1e-4
                and tcp_z >= pads_tcp + settings.floor_margin_m - 1e-4 and tcp_z >= lowest - 1e-9)

    # Start at the grasp point's surface (or as low as the floor lets the pads go) and step down.
    tcp_z = max(float(point[2]), lowest)
    blocked = "a jaw's footprint or pad is blocked at the grasp point's height"
    if not free(tcp_z):
        return Conversion(None, blocked, record)
    pads_tcp = _pads_lowest_tcp(jaws.pads, opening, observation, heights, centre[:2], yaw, float(point[2]))
    record["pads_lowest_tcp"] = pads_tcp - floor_z
    if not free(tcp_z):
        return Conversion(None, blocked, record)
    # Down in steps to the full descent or the floor, whichever comes first, while nothing is in the way.
    bottom = max(float(point[2]) - settings.max_descent_m, lowest)
    steps = min(int(settings.max_descent_m / settings.depth_step_m + 1e-9),
                int((tcp_z - bottom + 1e-9) / settings.depth_step_m))
    unobstructed = tcp_z - settings.depth_step_m * steps
    for _ in range(steps):
        if not free(tcp_z - settings.depth_step_m):
            break
        tcp_z -= settings.depth_step_m
    # The palm comes down over the whole opening: it must stay above what is under it.
    if math.isfinite(jaws.palm_clearance):
        opening_px = min(width + jaws.opening_margin, jaws.max_opening) / metres_per_px
        under_hand = _footprint_top(observation, heights, np.array([grasp.u, grasp.v]), axis, opening_px, d2_px)
        record["under_hand_top"] = under_hand - floor_z
        tcp_z = max(tcp_z, under_hand + settings.floor_margin_m - jaws.palm_clearance)
    # The rest of the hand below the palm must also stay above what is under each of its cells, between
    # the lowest TCP the floor allows and the highest at which the pads still reach below the grasp point.
    stopped_by = ""
    tcp_range = (lowest - settings.floor_margin_m, float(point[2]) - settings.jaw_clearance_m + jaws.reach_below_tcp)
    for part in jaws.parts:
        lowest_tcp = _part_lowest_tcp(_coarse_cells_at(part, opening), observation, heights, centre[:2], yaw, tcp_range,
                                      PART_LEVEL_STEP_M) + settings.floor_margin_m
        record[f"lowest_tcp_{part.name.replace(' ', '_')}"] = lowest_tcp - floor_z
        if lowest_tcp > tcp_z:
            tcp_z, stopped_by = lowest_tcp, part.name
    if tcp_z - jaws.reach_below_tcp > point[2] - settings.jaw_clearance_m:
        why = f" ({stopped_by} would come down on something first)" if stopped_by else ""
        return Conversion(None, f"the pads would not reach below the grasp point's surface{why}", record)
    record["grasp_depth"] = tcp_z - floor_z
    return Conversion(WorldGrasp(point=np.array([centre[0], centre[1], point[2]]), yaw=yaw, opening=opening,
                                 depth=float(tcp_z), width=width), "", record, unobstructed)
