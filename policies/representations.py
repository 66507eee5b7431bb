"""The three grasp representations, as pure values that convert to the harness's image grasp.

Angles are in the image, from image right toward image up (counter-clockwise as shown).

- :class:`OAR` (paper A): grasp point (x, y), width w, jaw sizes d1 < d2, and an arrow theta
  in [0, 2 pi) from the grasp point toward the d1 jaw (the single finger of the KG-3).
- :class:`Triangle` (paper B): (x, y) is the midpoint of the triangle's base, where the two
  paired fingers sit (base width d); the single finger sits at the apex, w away along theta.
- :class:`Rectangle` (GG-CNN, Cornell): centre, length w across the jaws, jaw size h, and
  theta modulo pi (a parallel jaw is symmetric).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from harness.contract import ImageGrasp

TWO_PI = 2 * math.pi


def _direction(theta: float) -> np.ndarray:
    """Unit vector in pixel coordinates (u right, v down) of an image angle."""
    return np.array([math.cos(theta), -math.sin(theta)])


@dataclass(frozen=True)
class OAR:
    x: float
    y: float
    w: float
    d1: float
    d2: float
    theta: float
    confidence: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", self.theta % TWO_PI)

    def to_image_grasp(self) -> ImageGrasp:
        return ImageGrasp(self.x, self.y, self.theta, self.w, (self.d1, self.d2), self.confidence)

    @classmethod
    def from_image_grasp(cls, grasp: ImageGrasp, d1: float, d2: float) -> OAR:
        sizes = grasp.jaw_sizes_px or (d1, d2)
        return cls(grasp.u, grasp.v, grasp.width_px, sizes[0], sizes[1], grasp.theta, grasp.confidence)

    @property
    def d1_jaw(self) -> np.ndarray:
        """Pixel of the d1 jaw's centre (the single finger): where the arrow points."""
        return np.array([self.x, self.y]) + self.w / 2 * _direction(self.theta)

    @property
    def d2_jaw(self) -> np.ndarray:
        return np.array([self.x, self.y]) - self.w / 2 * _direction(self.theta)

    def draw(self, image):
        """Draw as paper A's figures do: the jaw line, the two jaws across it, the arrow's head."""
        from PIL import ImageDraw

        draw = ImageDraw.Draw(image)
        normal = np.array([-_direction(self.theta)[1], _direction(self.theta)[0]])
        draw.line([tuple(self.d2_jaw), tuple(self.d1_jaw)], fill=(255, 0, 0), width=2)
        for centre, size in ((self.d1_jaw, self.d1), (self.d2_jaw, self.d2)):
            draw.line([tuple(centre - normal * size / 2), tuple(centre + normal * size / 2)], fill=(0, 0, 255), width=3)
        draw.ellipse([self.d1_jaw[0] - 3, self.d1_jaw[1] - 3, self.d1_jaw[0] + 3, self.d1_jaw[1] + 3],
                     fill=(255, 255, 0))
        return image


@dataclass(frozen=True)
class Triangle:
    x: float
    y: float
    w: float
    theta: float
    d: float
    confidence: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", self.theta % TWO_PI)

    @property
    def apex(self) -> np.ndarray:
        return np.array([self.x, self.y]) + self.w * _direction(self.theta)

    def to_image_grasp(self, d1: float | None = None) -> ImageGrasp:
        """The grasp centre lies halfway between base and apex; the arrow points at the apex."""
        centre = np.array([self.x, self.y]) + self.w / 2 * _direction(self.theta)
        sizes = (d1, self.d) if d1 is not None else None
        return ImageGrasp(float(centre[0]), float(centre[1]), self.theta, self.w, sizes, self.confidence)

    @classmethod
    def from_image_grasp(cls, grasp: ImageGrasp, d: float) -> Triangle:
        base = np.array([grasp.u, grasp.v]) - grasp.width_px / 2 * _direction(grasp.theta)
        return cls(float(base[0]), float(base[1]), grasp.width_px, grasp.theta, d, grasp.confidence)

    def draw(self, image):
        from PIL import ImageDraw

        normal = np.array([-_direction(self.theta)[1], _direction(self.theta)[0]])
        base = np.array([self.x, self.y])
        corners = [tuple(base + normal * self.d / 2), tuple(base - normal * self.d / 2), tuple(self.apex)]
        ImageDraw.Draw(image).polygon(corners, outline=(255, 0, 0), width=2)
        return image


@dataclass(frozen=True)
class Rectangle:
    x: float
    y: float
    w: float
    h: float
    theta: float
    confidence: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", self.theta % math.pi)

    def to_image_grasp(self) -> ImageGrasp:
        return ImageGrasp(self.x, self.y, self.theta, self.w, (self.h, self.h), self.confidence)

    def corners(self) -> np.ndarray:
        along = _direction(self.theta) * self.w / 2
        across = np.array([-along[1], along[0]]) / max(self.w, 1e-9) * self.h
        centre = np.array([self.x, self.y])
        return np.array([centre + along + across, centre + along - across, centre - along - across,
                         centre - along + across])

    def draw(self, image):
        from PIL import ImageDraw

        ImageDraw.Draw(image).polygon([tuple(c) for c in self.corners()], outline=(255, 0, 0), width=2)
        return image
