"""Network output maps -> grasp candidates, for each representation (pure numpy and scipy)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from harness.contract import ImageGrasp, PolicyError
from policies.representations import OAR, TWO_PI, Rectangle, Triangle

CENTRED_STEP = 1e-9
"""How much less confident each next pixel of a centred read-out reads (10,000 pixels: 1e-5)."""
MODE_SEPARATION_DEG = 30.0
"""How far apart (degrees) the angles that ``angle_modes`` reads at one pixel lie at least."""
EVERY_ANGLE = round(360.0 / MODE_SEPARATION_DEG)
"""Every angle ``angle_modes`` can read at one pixel, as the network policies' ``plan_again`` reads them.
In the triangle network's known 10-object pile, 20 of 233 steps had no usable grasp, each time five in a
row in an unchanged pile whose best angles at every confident pixel put a jaw on a neighbour; read at
every angle, three of those four piles offered grasps that convert."""


@dataclass(frozen=True, eq=False)  # arrays
class Candidates:
    """Image grasps as arrays, in rank order: a dense read-out has thousands, and building each one's
    objects (a representation, its image grasp, that shifted into the image) cost AFFGA-Net's plan more
    than its network. One :class:`~harness.contract.ImageGrasp` is made per candidate, at the end."""

    u: np.ndarray
    v: np.ndarray
    theta: np.ndarray
    width_px: np.ndarray
    confidence: np.ndarray
    jaw_sizes_px: tuple[float, float] | None = None
    """Every candidate's (d1, d2) footprints; None: the gripper's own, mapped by depth."""

    @classmethod
    def empty(cls, jaw_sizes_px: tuple[float, float] | None = None) -> Candidates:
        nothing = np.zeros(0)
        return cls(nothing, nothing, nothing, nothing, nothing, jaw_sizes_px)

    @classmethod
    def of(cls, grasps: list[ImageGrasp]) -> Candidates:
        """Grasps that share one ``jaw_sizes_px``, as arrays."""
        sizes = {g.jaw_sizes_px for g in grasps}
        if len(sizes) > 1:
            raise PolicyError(f"candidates of one read-out share their jaw sizes, got {sorted(map(str, sizes))}")
        u, v, theta, width, confidence = np.array([(g.u, g.v, g.theta, g.width_px, g.confidence) for g in grasps],
                                                  float).reshape(-1, 5).T
        return cls(u, v, theta, width, confidence, sizes.pop() if sizes else None)

    def __len__(self) -> int:
        return len(self.u)

    def take(self, index: np.ndarray) -> Candidates:
        return replace(self, u=self.u[index], v=self.v[index], theta=self.theta[index],
                       width_px=self.width_px[index], confidence=self.confidence[index])

    def then(self, other: Candidates) -> Candidates:
        """These candidates, then ``other``'s (with the same jaw sizes)."""
        if other.jaw_sizes_px != self.jaw_sizes_px:
            raise PolicyError(f"candidates with jaw sizes {other.jaw_sizes_px} cannot follow ones with "
                              f"{self.jaw_sizes_px}")

        def joined(name: str) -> np.ndarray:
            return np.concatenate([getattr(self, name), getattr(other, name)])

        return replace(self, u=joined("u"), v=joined("v"), theta=joined("theta"), width_px=joined("width_px"),
                       confidence=joined("confidence"))

    def rows(self):
        """(u, v, theta, width_px, confidence) of each, as Python floats."""
        return zip(self.u.tolist(), self.v.tolist(), self.theta.tolist(), self.width_px.tolist(),
                   self.confidence.tolist(), strict=True)

    def identities(self):
        """(u, v, theta, width_px) of each: what makes two candidates the same grasp."""
        return zip(self.u.tolist(), self.v.tolist(), self.theta.tolist(), self.width_px.tolist(), strict=True)

    def grasps(self) -> list[ImageGrasp]:
        sizes = self.jaw_sizes_px
        return [ImageGrasp(u, v, theta, w, sizes, q) for u, v, theta, w, q in self.rows()]


def _peaks(quality: np.ndarray, threshold: float, mode: str, min_distance: int,
           limit: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (rows, cols) to read grasps at, best first, at most ``limit``: every pixel above the
    threshold, local maxima, or the global max."""
    if mode == "max":
        row, col = np.unravel_index(int(np.argmax(quality)), quality.shape)
        keep = quality[row, col] > threshold
        return np.array([row] if keep else [], int), np.array([col] if keep else [], int)
    if mode == "all":
        rows, cols = np.nonzero(quality > threshold)
    elif mode == "peaks":
        size = 2 * min_distance + 1
        is_peak = (quality == ndimage.maximum_filter(quality, size=size, mode="constant", cval=-np.inf))
        rows, cols = np.nonzero(is_peak & (quality > threshold))
    else:
        raise PolicyError(f"mode must be all, peaks or max, got {mode!r}")
    order = np.argsort(-quality[rows, cols], kind="stable")[:limit]
    return rows[order], cols[order]


def bin_to_angle(index, bins: int):
    """Angle bin (an int, or an array of them) -> radians in [0, 2 pi): bin k covers [k, k + 1) x 2 pi / bins
    and reads as its start."""
    return (index % bins) * 2 * math.pi / bins


def oar_read(confidence: np.ndarray, angles: np.ndarray, width: np.ndarray, width_scale: float,
             d1_px: float, d2_px: float, threshold: float = 0.5, mode: str = "all", sigma: float = 1.0,
             min_distance: int = 2, limit: int | None = None, width_sigma: float = 1.0,
             angle_modes: int = 1, angle_logits: bool = True,
             mode_separation_deg: float = MODE_SEPARATION_DEG, centred: bool = False) -> Candidates:
    """AFFGA-Net maps (sigmoid outputs: confidence HxW and width HxW in [0, 1]; angles KxHxW, the bins'
    logits or their sigmoids, read only as ``angles[:, rows, cols]`` for the best bin at each candidate
    pixel, so a map that converts only what is indexed serves) -> OAR-models as
    :class:`Candidates` (the grasp centre at each pixel).

    ``mode="all"``: every pixel above the threshold is an OAR-model, best first, as paper A's eq. 11
    maximises Q over all of them subject to the jaw-height test (a local maximum alone fails
    whenever its one width puts a jaw on the object). No cap by default: with the 1,000 most confident
    pixels only, a confident object whose widths all fail hid every other object's grasps, and the
    main job counted 285 of 690 steps as no grasp; without, 115 of 497.

    ``sigma`` blurs the confidence map before its pixels are ranked and ``width_sigma`` the width map
    (the released code blurs both by 1 px): a wider confidence blur puts the first candidates inside a
    confident region rather than at its edge, and widths blurred as widely would shrink at the edges.

    ``angle_modes`` > 1 also reads each pixel's next most probable angles, each at least
    ``mode_separation_deg`` from those read before it (the bins next to the best are the same grasp
    turned a few degrees): a grasp whose best angle puts a jaw on a neighbour may be free turned the
    other way. A copy's confidence is the pixel's times its angle's probability over the best angle's
    (``angle_logits``: the bins are logits, else probabilities), so a pixel the network sees as
    ambiguous offers both angles early and a clear one offers its second late, or not at all if that
    falls under the threshold.

    ``centred`` (with ``mode="all"``) ranks the pixels of each confident region (a connected run above the
    threshold) from the region's confidence-weighted centre outwards, the regions by their peaks, each
    pixel reading its region's peak confidence (less a hair per rank, so the order holds): paper A's
    regions run along a part, and a parallel jaw that grasps a part off its centre of mass lets it turn
    about the jaw line.
    """
    if sigma > 0:
        confidence = ndimage.gaussian_filter(confidence, sigma)
    if width_sigma > 0:
        width = ndimage.gaussian_filter(width, width_sigma)
    if angle_modes < 1:
        raise PolicyError(f"angle_modes must be at least 1, got {angle_modes}")
    bins = angles.shape[0]
    rows, cols = _peaks(confidence, threshold, mode, min_distance, limit)
    scores = confidence[rows, cols]
    if centred and rows.size:
        rows, cols, scores = centred_order(confidence, rows, cols, threshold)
    widths = width[rows, cols] * width_scale
    if not rows.size:
        return Candidates.empty((d1_px, d2_px))
    values = angles[:, rows, cols]
    modes = angle_mode_bins(values, angle_modes, round(mode_separation_deg / 360.0 * bins))
    if angle_modes > 1:
        probability = 1.0 / (1.0 + np.exp(-values.astype(float))) if angle_logits else values.astype(float)
        picked = np.take_along_axis(probability, modes, axis=0)
        joint = (scores[None] * picked / np.maximum(picked[:1], 1e-12)).ravel()  # mode-major: originals first
        order = np.argsort(-joint, kind="stable")
        keep = order[joint[order] > threshold]
        mode_of, pixel_of = np.divmod(keep, rows.size)
        scored = joint[keep]
    else:
        mode_of, pixel_of, scored = np.zeros(rows.size, int), np.arange(rows.size), scores
    theta = np.mod(bin_to_angle(modes[mode_of, pixel_of], bins), TWO_PI)
    return Candidates(cols[pixel_of].astype(float), rows[pixel_of].astype(float), theta,
                      widths[pixel_of].astype(float), scored.astype(float), (d1_px, d2_px))


def oar_candidates(*args, **kwargs) -> list[OAR]:
    """:func:`oar_read`'s grasps as :class:`~policies.representations.OAR` objects."""
    read = oar_read(*args, **kwargs)
    d1, d2 = read.jaw_sizes_px or (0.0, 0.0)
    return [OAR(x, y, w, d1, d2, theta, q) for x, y, theta, w, q in read.rows()]


def centred_order(confidence: np.ndarray, rows: np.ndarray, cols: np.ndarray,
                  threshold: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``rows``, ``cols`` (pixels above ``threshold``) re-ordered region by region, best peak first, each
    region's from its confidence-weighted centre outwards, with the scores that keep that order."""
    regions, count = ndimage.label(confidence > threshold, structure=np.ones((3, 3)))
    label = regions[rows, cols]
    q = confidence[rows, cols].astype(float)
    index = np.arange(1, count + 1)
    peak = np.asarray(ndimage.maximum(confidence, regions, index), float)
    weight = np.maximum(np.bincount(label, q, count + 1)[1:], 1e-12)
    centre_row = np.bincount(label, q * rows, count + 1)[1:] / weight
    centre_col = np.bincount(label, q * cols, count + 1)[1:] / weight
    distance = np.hypot(rows - centre_row[label - 1], cols - centre_col[label - 1])
    order = np.lexsort((distance, -peak[label - 1]))
    rank = np.empty(len(order), float)
    rank[order] = np.arange(len(order))
    scores = peak[label - 1] - CENTRED_STEP * rank
    return rows[order], cols[order], scores[order]


def angle_mode_bins(values: np.ndarray, count: int, separation: int) -> np.ndarray:
    """(count, N) bins: each column's best bin of ``values`` (bins x N), then its best at least
    ``separation`` bins (around the circle) from every bin already picked."""
    bins = values.shape[0]
    picked = [np.argmax(values, axis=0)]
    masked = values.astype(float)
    index = np.arange(bins)[:, None]
    for _ in range(count - 1):
        gap = np.abs(index - picked[-1][None])
        masked = np.where(np.minimum(gap, bins - gap) < max(separation, 1), -np.inf, masked)
        picked.append(np.argmax(masked, axis=0))
    return np.stack(picked)


def _unit(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of each angle by :mod:`math`, as the representations' geometry computes them (a read
    has few distinct angles: the bins)."""
    distinct, index = np.unique(theta, return_inverse=True)
    cos = np.array([math.cos(t) for t in distinct.tolist()])
    sin = np.array([math.sin(t) for t in distinct.tolist()])
    return cos[index], sin[index]


def _triangles(confidence: np.ndarray, angles: np.ndarray, width: np.ndarray, width_scale: float, base_px: float,
               threshold: float, mode: str, sigma: float, min_distance: int, limit: int | None, angle_modes: int,
               centred: bool) -> tuple[Candidates, tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The maps read at the grasp centres (the AGA region), each triangle's base midpoint, half its width
    behind the centre, away from the apex, and that half width along the arrow (pixels, x and y)."""
    read = oar_read(confidence, angles, width, width_scale, 0.0, base_px, threshold, mode, sigma, min_distance,
                    limit, angle_modes=angle_modes, centred=centred)
    cos, sin = _unit(read.theta)
    half = read.width_px / 2
    along = (half * cos, half * -sin)
    return read, (read.u - along[0], read.v - along[1]), along


def triangle_read(confidence: np.ndarray, angles: np.ndarray, width: np.ndarray, width_scale: float,
                  base_px: float, d1_px: float, threshold: float = 0.5, mode: str = "all", sigma: float = 1.0,
                  min_distance: int = 2, limit: int | None = None, angle_modes: int = 1,
                  centred: bool = False) -> Candidates:
    """Triangle-network maps (grasp-class probability, angle logits or sigmoids, width) -> triangles as
    :class:`Candidates`, each at its grasp centre, halfway between base and apex, with jaw sizes
    (``d1_px``, ``base_px``), as :meth:`~policies.representations.Triangle.to_image_grasp` places them
    (from the base, so the same floats)."""
    read, base, along = _triangles(confidence, angles, width, width_scale, base_px, threshold, mode, sigma,
                                   min_distance, limit, angle_modes, centred)
    return replace(read, u=base[0] + along[0], v=base[1] + along[1], jaw_sizes_px=(d1_px, base_px))


def triangle_candidates(confidence: np.ndarray, angles: np.ndarray, width: np.ndarray, width_scale: float,
                        base_px: float, threshold: float = 0.5, mode: str = "all", sigma: float = 1.0,
                        min_distance: int = 2, limit: int | None = None, angle_modes: int = 1,
                        centred: bool = False) -> list[Triangle]:
    """:func:`triangle_read`'s grasps as :class:`~policies.representations.Triangle` objects (base and apex)."""
    read, (x, y), _ = _triangles(confidence, angles, width, width_scale, base_px, threshold, mode, sigma,
                                 min_distance, limit, angle_modes, centred)
    return [Triangle(bx, by, w, theta, base_px, q) for bx, by, (_, _, theta, w, q)
            in zip(x.tolist(), y.tolist(), read.rows(), strict=True)]


def rectangle_read(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                   width_scale: float = 150.0, jaw_px: float = 20.0, mode: str = "peaks", sigma: float = 2.0,
                   min_distance: int = 20, centred: bool = False) -> Candidates:
    """GG-CNN maps -> rectangles as :class:`Candidates`: theta = atan2(sin, cos) / 2, width x 150 px, read at
    the blurred quality map's peaks as the released code does (above 0.2, at most 20), or with ``mode="all"``
    at every pixel above 0.5, best first, as AFFGA-Net's maps are read (``centred``: see :func:`oar_read`)."""
    if sigma > 0:
        quality = ndimage.gaussian_filter(quality, sigma)
    threshold, limit = (0.5, None) if mode == "all" else (0.2, 20)
    rows, cols = _peaks(quality, threshold, mode, min_distance, limit)
    scores = quality[rows, cols].astype(float)
    if centred and rows.size:
        rows, cols, scores = centred_order(quality, rows, cols, threshold)
    theta = np.array([math.atan2(s, c) / 2 for s, c in zip(sin2[rows, cols].tolist(), cos2[rows, cols].tolist(),
                                                          strict=True)])
    return Candidates(cols.astype(float), rows.astype(float), np.mod(theta, math.pi).reshape(-1),
                      (width[rows, cols] * width_scale).astype(float), np.where(scores < 1.0, scores, 1.0),
                      (jaw_px, jaw_px))


def rectangle_candidates(*args, **kwargs) -> list[Rectangle]:
    """:func:`rectangle_read`'s grasps as :class:`~policies.representations.Rectangle` objects."""
    read = rectangle_read(*args, **kwargs)
    h = read.jaw_sizes_px[0] if read.jaw_sizes_px else 0.0
    return [Rectangle(x, y, w, h, theta, q) for x, y, theta, w, q in read.rows()]
