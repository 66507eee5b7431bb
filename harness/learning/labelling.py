"""Grasp labels from ground truth, the way paper A's annotators drew AGA-models; pure geometry.

For every object in view the labeller takes the part of it the descending fingers meet (its
pixels above the pads' lowest point at the deepest grasp the harness would try), finds the
narrowest direction across it through its centre, and walks the part's central axis, which runs
across that direction. At each step along the axis the chord across the part, padded so that the
jaws land beside it and widened by ``width_tolerance``, gives the grasp width; the two arrow
directions are tried with the harness's own image-to-world conversion (eq. 11, the jaw footprints,
the palm), which is paper A's free-space rule with s_th = d2, from the middle and both edges of the
region: both pass -> a symmetric label, one passes -> a one-way label whose arrow points at the d1 jaw (the side
with less room), none -> no label there; when nothing across the narrowest direction converts, the
next narrowest directions are tried. A hollow part (a mug or a cup standing up: its centre lies
deeper than the pads reach, so every grasp through it is refused) gets one-way labels across its rim
instead, the d1 jaw inside, as a person grasps a mug by its rim. Round parts (all chords through the centre within
``round_ratio``) get an any-angle label at their centre if every direction converts. The grasp
region is at most ``region_width_m`` (L = 1 cm) wide across the axis.

Labels are sparse (one row per labelled pixel) and rasterise into the networks' training maps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.contract import ANGLE_BINS, ImageGrasp, JawGeometry, Observation, surface_heights
from harness.trials.conversion import ConversionSettings, image_to_world

ANY, ONE_WAY, SYMMETRIC = 0, 1, 2
KIND_NAMES = {ANY: "any", ONE_WAY: "one-way", SYMMETRIC: "symmetric"}


@dataclass(frozen=True)
class LabelSettings:
    region_width_m: float = 0.01
    """L: the grasp region's width across the central axis."""
    axis_half_length_m: float = 0.03
    """How far from the part's centre along its axis grasps are labelled (long parts tilt when
    lifted far from their centre of mass)."""
    round_ratio: float = 1.15
    """A part whose longest chord through its centre is within this factor of its shortest is round."""
    directions: int = 24
    """Chord directions tried across [0, pi) to find the narrowest."""
    round_directions: int = 24
    """Arrow directions across [0, 2 pi) that must all convert for an any-angle label."""
    fallback_directions: int = 3
    """Directions tried, narrowest first, when no grasp across the narrowest one converts."""
    step_px: int = 2
    """Spacing of the grasps tried along the axis."""
    width_pad_px: float = 2.0
    """Added to each side of the chord, so that the jaw points land beside the part. The region's
    half width is added too, so that from anywhere in the region both jaws land beside it."""
    min_part_px: int = 30
    width_tolerance: float = 0.15
    """The width label is the padded chord times (1 + this), and a label is kept only where the grasp
    converts at both widths: a network whose width comes out that much short (one pixel in ten of the
    first shipped AFFGA-Net: predicted / label 0.79) still proposes a width the conversion accepts."""
    band_edges: bool = True
    """Check the conversion from both edges of a step's band across the axis too, not only from its
    middle: every pixel of the band is labelled, and from an edge a jaw's footprint can reach a
    neighbour (label precision 90.5 % -> 97.6 % on the same 42 verified labels)."""
    every_pixel: bool = False
    """Check the conversion at every labelled pixel, at each of its angles (an any-angle label at the
    ``round_directions``), not only at each band's middle and edges: a pixel the checks passed over can
    still be one the conversion refuses. A symmetric label that converts one way only becomes one-way
    there; a pixel none of whose grasps converts is dropped."""

    @classmethod
    def first(cls) -> LabelSettings:
        """The labeller that made the first shipped weights' data."""
        return cls(width_tolerance=0.0, band_edges=False)


def angle_bin(theta: float | np.floating, bins: int = ANGLE_BINS) -> int:
    return math.floor((theta % (2 * math.pi)) / (2 * math.pi) * bins) % bins


def bin_centres(bins: int = ANGLE_BINS) -> np.ndarray:
    return (np.arange(bins) + 0.5) * 2 * math.pi / bins


@dataclass
class GraspLabels:
    """Sparse AGA labels: one row per labelled pixel."""

    rows: np.ndarray
    cols: np.ndarray
    angles: np.ndarray
    """(N, K) bool: admissible arrow-angle bins (all for any-angle, one for one-way, two opposite
    for symmetric)."""
    width_px: np.ndarray
    kind: np.ndarray
    theta: np.ndarray
    """The label's first admissible angle (the narrowest direction for any-angle labels): what a
    rectangle label takes, modulo pi."""
    object_index: np.ndarray

    @classmethod
    def empty(cls, bins: int = ANGLE_BINS) -> GraspLabels:
        return cls(np.zeros(0, np.int16), np.zeros(0, np.int16), np.zeros((0, bins), bool), np.zeros(0, np.float32),
                   np.zeros(0, np.int8), np.zeros(0, np.float32), np.zeros(0, np.int16))

    def __len__(self) -> int:
        return len(self.rows)

    @classmethod
    def concatenate(cls, parts: list[GraspLabels]) -> GraspLabels:
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, name) for p in parts]) for name in
                     ("rows", "cols", "angles", "width_px", "kind", "theta", "object_index")))

    def arrays(self) -> dict[str, np.ndarray]:
        """For ``np.savez``: the angle sets bit-packed."""
        return {"label_rows": self.rows, "label_cols": self.cols, "label_angles": np.packbits(self.angles, axis=1),
                "label_width_px": self.width_px, "label_kind": self.kind, "label_theta": self.theta,
                "label_object": self.object_index}

    @classmethod
    def from_arrays(cls, arrays, bins: int = ANGLE_BINS) -> GraspLabels:
        angles = np.unpackbits(arrays["label_angles"], axis=1, count=bins).astype(bool)
        return cls(arrays["label_rows"], arrays["label_cols"], angles, arrays["label_width_px"], arrays["label_kind"],
                   arrays["label_theta"], arrays["label_object"])

    def select(self, keep: np.ndarray) -> GraspLabels:
        """The rows where ``keep`` (a bool per row) is True."""
        return GraspLabels(*(getattr(self, name)[keep] for name in
                             ("rows", "cols", "angles", "width_px", "kind", "theta", "object_index")))

    def index_map(self, shape: tuple[int, int]) -> np.ndarray:
        """(H, W) int: the label row at each pixel, -1 where none."""
        index = np.full(shape, -1, np.int32)
        index[self.rows, self.cols] = np.arange(len(self))
        return index

    def text_lines(self) -> list[str]:
        """The released per-pixel format: ``row col [theta1 [theta2]] width_px`` (3 fields = any
        angle, 4 = one-way, 5 = symmetric), angles in radians."""
        lines = []
        for i in range(len(self)):
            head = f"{int(self.rows[i])} {int(self.cols[i])}"
            theta = float(self.theta[i]) % (2 * math.pi)
            if self.kind[i] == ANY:
                lines.append(f"{head} {self.width_px[i]:.1f}")
            elif self.kind[i] == ONE_WAY:
                lines.append(f"{head} {theta:.4f} {self.width_px[i]:.1f}")
            else:
                lines.append(f"{head} {theta:.4f} {(theta + math.pi) % (2 * math.pi):.4f} {self.width_px[i]:.1f}")
        return lines


def _direction(theta: float) -> np.ndarray:
    """Pixel-space unit vector (u right, v down) of an image angle (counter-clockwise from +u)."""
    return np.array([math.cos(theta), -math.sin(theta)])


def label_observation(observation: Observation, segmentation: np.ndarray, jaws: JawGeometry, floor_z: float,
                      settings: LabelSettings = LabelSettings(),
                      conversion: ConversionSettings = ConversionSettings()) -> GraspLabels:
    """AGA labels for every object seen in ``segmentation`` (object index per pixel, -1 elsewhere)."""
    heights = surface_heights(observation)
    parts = []
    for index in np.unique(segmentation[segmentation >= 0]):
        labels = _label_object(observation, segmentation == index, int(index), heights, jaws, floor_z, settings,
                               conversion)
        if labels is not None:
            parts.append(labels)
    return GraspLabels.concatenate(parts)


def _label_object(observation: Observation, mask: np.ndarray, index: int, heights: np.ndarray, jaws: JawGeometry,
                  floor_z: float, settings: LabelSettings, conversion: ConversionSettings) -> GraspLabels | None:
    def try_grasp(u: float, v: float, theta: float, width_px: float) -> bool:
        """Both the label's width and the padded chord it was widened from convert."""
        return all(image_to_world(ImageGrasp(float(u), float(v), float(theta), float(w)), observation, jaws, floor_z,
                                  conversion, heights).ok
                   for w in {width_px, width_px / (1 + settings.width_tolerance)})

    labels = _object_labels(observation, mask, index, heights, jaws, floor_z, settings, conversion, try_grasp)
    if labels is None or not settings.every_pixel:
        return labels
    return _converting_pixels(labels, try_grasp, settings)


def _converting_pixels(labels: GraspLabels, try_grasp, settings: LabelSettings) -> GraspLabels | None:
    """``labels`` where each pixel's own grasps convert (:attr:`LabelSettings.every_pixel`)."""
    keep = np.ones(len(labels), bool)
    kind, theta, angles = labels.kind.copy(), labels.theta.copy(), labels.angles.copy()
    round_thetas = 2 * np.pi * np.arange(settings.round_directions) / settings.round_directions
    for i in range(len(labels)):
        u, v, width = labels.cols[i], labels.rows[i], labels.width_px[i]
        if kind[i] == ANY:
            keep[i] = all(try_grasp(u, v, t, width) for t in round_thetas)
            continue
        ways = [float(theta[i])] + ([float(theta[i]) + np.pi] if kind[i] == SYMMETRIC else [])
        ok = [try_grasp(u, v, t, width) for t in ways]
        if not any(ok):
            keep[i] = False
        elif not all(ok):
            way = ways[ok.index(True)] % (2 * np.pi)
            kind[i], theta[i] = ONE_WAY, way
            angles[i] = False
            angles[i, angle_bin(way)] = True
    checked = GraspLabels(labels.rows, labels.cols, angles, labels.width_px, kind, theta, labels.object_index)
    return checked.select(keep) if keep.any() else None


def _object_labels(observation: Observation, mask: np.ndarray, index: int, heights: np.ndarray, jaws: JawGeometry,
                   floor_z: float, settings: LabelSettings, conversion: ConversionSettings,
                   try_grasp) -> GraspLabels | None:
    """One object's labels as its bands' checks (``try_grasp``) find them; None: none."""
    if mask.sum() < settings.min_part_px:
        return None
    top = float(np.nanpercentile(heights[mask], 98))
    deepest_tcp = max(top - conversion.max_descent_m, floor_z + jaws.reach_below_tcp + conversion.floor_margin_m)
    part = mask & (np.nan_to_num(heights, nan=-np.inf) >= deepest_tcp - jaws.reach_below_tcp)
    rows, cols = np.nonzero(part)
    if len(rows) < settings.min_part_px:
        return None
    points = np.stack([cols, rows], axis=1).astype(float)
    centre = points.mean(axis=0)
    metres_per_px = float(np.median(observation.depth[mask])) / observation.intrinsics.fx
    angles = np.pi * np.arange(settings.directions) / settings.directions
    chords = np.array([_chord(points, centre, a)[0] for a in angles])
    valid = chords > 0
    if not valid.any():
        return None
    narrowest = float(angles[np.argmin(np.where(valid, chords, np.inf))])
    half_region = settings.region_width_m / metres_per_px / 2

    iu, iv = int(np.rint(centre[0])), int(np.rint(centre[1]))
    if mask[iv, iu] and not part[iv, iu]:  # hollow, seen from above: a mug's or a cup's rim round its inside
        labels = _rim_labels(points, rows, cols, centre, index, half_region, settings, try_grasp)
        if labels is not None:
            return labels

    if valid.all() and chords.max() / chords.min() < settings.round_ratio:
        width = (float(chords.max()) + 1 + 2 * (settings.width_pad_px + half_region)) * (1 + settings.width_tolerance)
        thetas = 2 * np.pi * np.arange(settings.round_directions) / settings.round_directions
        if all(try_grasp(centre[0], centre[1], t, width) for t in thetas):
            near = np.linalg.norm(points - centre, axis=1) <= half_region
            count = int(near.sum())
            return GraspLabels(rows[near].astype(np.int16), cols[near].astype(np.int16),
                               np.ones((count, ANGLE_BINS), bool), np.full(count, width, np.float32),
                               np.full(count, ANY, np.int8), np.full(count, narrowest, np.float32),
                               np.full(count, index, np.int16))

    # The narrowest direction first; if no grasp across it converts (a neighbour in the way, or the
    # part seen cut short by one on top), the next narrowest directions at least 30 degrees apart.
    order = [int(k) for k in np.argsort(np.where(valid, chords, np.inf)) if valid[k]]
    tried: list[float] = []
    for k in order:
        angle = float(angles[k])
        if len(tried) >= settings.fallback_directions or any(
                abs((angle - a + np.pi / 2) % np.pi - np.pi / 2) < np.radians(30) for a in tried):
            continue
        tried.append(angle)
        labels = _walk_axis(points, rows, cols, centre, angle, index, metres_per_px, half_region, settings, try_grasp)
        if labels is not None:
            return labels
    return None


def _rim_labels(points, rows, cols, centre, index, half_region, settings, try_grasp):
    """One-way labels across the wall of a hollow part, the arrow (the d1 jaw) pointing inside.

    The rim is cut into ``round_directions`` sectors round the centre; in each, the wall is the first
    run of the part's pixels outward along the sector's ray, and its width is padded as an axis
    step's chord is. A sector is labelled where the grasp converts from its middle and, with
    ``band_edges``, from both its tangential edges.
    """
    offsets = points - centre
    selected: list[np.ndarray] = []
    thetas, widths = [], []
    for k in range(settings.round_directions):
        bearing = 2 * np.pi * k / settings.round_directions
        s, t = offsets @ _direction(bearing), offsets @ _direction(bearing + np.pi / 2)
        along_ray = np.sort(s[(np.abs(t) <= 0.75) & (s > 0)])
        if len(along_ray) < 2:
            continue
        breaks = np.nonzero(np.diff(along_ray) > 1.5)[0]
        inner, outer = float(along_ray[0]), float(along_ray[breaks[0]] if len(breaks) else along_ray[-1])
        width = (outer - inner + 1 + 2 * (settings.width_pad_px + half_region)) * (1 + settings.width_tolerance)
        mid = centre + _direction(bearing) * (inner + outer) / 2
        half_sector = max((inner + outer) / 2 * np.pi / settings.round_directions, 0.5)
        tangent = _direction(bearing + np.pi / 2) * half_sector
        theta = bearing + np.pi
        band_points = (mid, mid + tangent, mid - tangent) if settings.band_edges else (mid,)
        if not all(try_grasp(p[0], p[1], theta, width) for p in band_points):
            continue
        band = (np.abs(t) <= half_sector) & (s >= inner - 0.5) & (s <= outer + 0.5)
        if band.any():
            selected.append(np.nonzero(band)[0])
            thetas.append(theta % (2 * np.pi))
            widths.append(width)
    if not selected:
        return None
    return _band_labels(rows, cols, selected, [ONE_WAY] * len(selected), thetas, widths, index)


def _walk_axis(points, rows, cols, centre, angle, index, metres_per_px, half_region, settings, try_grasp):
    """Labels along the part's axis for grasps across ``angle``, or None if none converts."""
    across, along = _direction(angle), _direction(angle + np.pi / 2)
    s, t = (points - centre) @ across, (points - centre) @ along
    half_length = settings.axis_half_length_m / metres_per_px
    selected: list[np.ndarray] = []
    kinds, thetas_out, widths = [], [], []
    for t0 in np.arange(max(t.min(), -half_length), min(t.max(), half_length) + 1e-9, settings.step_px):
        on_line = np.abs(t - t0) <= 0.75
        if on_line.sum() < 2:
            continue
        low, high = float(s[on_line].min()), float(s[on_line].max())
        width = (high - low + 1 + 2 * (settings.width_pad_px + half_region)) * (1 + settings.width_tolerance)
        mid = centre + across * (low + high) / 2 + along * t0
        # The band's pixels lie up to half the region's width to either side of ``mid``: all must convert.
        band_points = ((mid, mid + across * half_region, mid - across * half_region) if settings.band_edges
                       else (mid,))
        ok = [all(try_grasp(p[0], p[1], a, width) for p in band_points) for a in (angle, angle + np.pi)]
        if not any(ok):
            continue
        band = (np.abs(t - t0) <= settings.step_px / 2) & (np.abs(s - (low + high) / 2) <= half_region)
        if not band.any():
            continue
        selected.append(np.nonzero(band)[0])
        kinds.append(SYMMETRIC if all(ok) else ONE_WAY)
        thetas_out.append(angle if ok[0] else angle + np.pi)
        widths.append(width)
    if not selected:
        return None
    return _band_labels(rows, cols, selected, kinds, thetas_out, widths, index)


def _band_labels(rows, cols, bands, kinds, thetas, widths, index) -> GraspLabels:
    """The labels of every pixel of each band (indices into ``rows`` and ``cols``), a band's kind, arrow
    angle and width on each of its pixels; a pixel on two bands keeps its first band's label."""
    members = np.concatenate(bands)
    counts = [len(m) for m in bands]
    kind = np.repeat(np.array(kinds, np.int8), counts)
    theta = np.repeat(np.array(thetas, np.float32), counts)
    bins = np.zeros((len(members), ANGLE_BINS), bool)
    for row, (k, th) in enumerate(zip(kind, theta, strict=True)):
        bins[row, angle_bin(th)] = True
        if k == SYMMETRIC:
            bins[row, angle_bin(th + np.pi)] = True
    _, first = np.unique(members, return_index=True)
    return GraspLabels(rows[members[first]].astype(np.int16), cols[members[first]].astype(np.int16), bins[first],
                       np.repeat(np.array(widths, np.float32), counts)[first], kind[first],
                       theta[first] % np.float32(2 * np.pi), np.full(len(first), index, np.int16))


def _chord(points: np.ndarray, centre: np.ndarray, angle: float) -> tuple[float, float]:
    """Length and midpoint offset of the part's chord through ``centre`` along an image angle."""
    across, along = _direction(angle), _direction(angle + np.pi / 2)
    on_line = np.abs((points - centre) @ along) <= 0.75
    if on_line.sum() < 2:
        return 0.0, 0.0
    s = (points[on_line] - centre) @ across
    return float(s.max() - s.min() + 1), float((s.max() + s.min()) / 2)
