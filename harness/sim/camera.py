"""The overhead RGB-D camera: renders what a policy sees, plus ground-truth segmentation."""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from harness import gl
from harness.contract import Observation
from harness.sim.scene import CAMERA_NAME, Scene

# MuJoCo cameras look along their -z axis with +y up; OpenCV cameras look along +z with +y down.
_OPENCV_FROM_MUJOCO_CAMERA = np.diag([1.0, -1.0, -1.0])
_ID_COLOURS = [int(mujoco.mjtRndFlag.mjRND_SEGMENT), int(mujoco.mjtRndFlag.mjRND_IDCOLOR)]
"""The scene's render flags that paint each visible geom in its segmentation id (its scene index + 1)."""
_GEOM = int(mujoco.mjtObj.mjOBJ_GEOM)


@dataclass(frozen=True)
class DepthNoise:
    """Active-stereo depth error of a RealSense D435i (paper A's camera), as Intel's depth-tuning
    guide models it: the RMS error grows with the square of the distance,
    ``z**2 * subpixel / (focal_px * baseline)``.

    The D435i's stereo baseline is 50 mm and its depth imager spans 87 degrees over 640 px (a focal
    length of 337 px); Intel quotes a subpixel matching accuracy of about 0.08 px for well-textured
    scenes. That gives 4.7 mm RMS at 1 m and 3.4 mm at the overhead camera's 0.85 m. ``dropout``
    pixels read 0, as pixels without a stereo match do (off by default: the renderer has no
    texture-less or specular failures to place them by).
    """

    subpixel: float = 0.08
    focal_px: float = 337.0
    baseline_m: float = 0.050
    dropout: float = 0.0

    @property
    def sigma_at_1m(self) -> float:
        return self.subpixel / (self.focal_px * self.baseline_m)

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``depth`` (float32) plus its error, computed in the noise's own array (no temporaries)."""
        noisy = rng.standard_normal(depth.shape, dtype=np.float32)
        noisy *= np.float32(self.sigma_at_1m)
        noisy *= np.square(depth, dtype=np.float32)
        noisy += depth
        if self.dropout > 0:
            noisy[rng.random(depth.shape) < self.dropout] = 0.0
        return noisy


def denoise_depth(depth: np.ndarray) -> np.ndarray:
    """A separable 5-pixel median (rows, then columns): what a grasp pipeline does to stereo depth
    before it reads surface heights, as the RealSense SDK's spatial filter does. It keeps object
    edges (a mean would smear them) and cuts the D435i's error about threefold."""
    return _median5(_median5(depth, axis=1), axis=0)


def _median5(image: np.ndarray, axis: int) -> np.ndarray:
    """Median of each pixel and its two neighbours either side along ``axis`` (edges repeated), by
    min/max alone: median(a, b, c, d, e) = median(e, max(min(a, b), min(c, d)), min(max(a, b), max(c, d))).
    Each neighbour pair's min and max serve two windows, so they are computed once."""
    padded = np.pad(image, [(2, 2) if k == axis else (0, 0) for k in range(image.ndim)], mode="edge")
    size = image.shape[axis]

    def span(array: np.ndarray, start: int, length: int) -> np.ndarray:
        return array[(slice(None),) * axis + (slice(start, start + length),)]

    first, second = span(padded, 0, size + 3), span(padded, 1, size + 3)
    pair_low, pair_high = np.minimum(first, second), np.maximum(first, second)
    low = np.maximum(span(pair_low, 0, size), span(pair_low, 2, size))
    high = np.minimum(span(pair_high, 0, size), span(pair_high, 2, size))
    median = np.minimum(low, high)
    np.maximum(low, high, out=low)  # the last steps in the arrays already made: a frame's allocations cost
    np.minimum(low, span(padded, 4, size), out=low)
    return np.maximum(median, low, out=median)


class OverheadCamera:
    """Renders the scene's overhead camera; one renderer reused for every frame."""

    def __init__(self, scene: Scene, noise: DepthNoise | None = None, rng: np.random.Generator | None = None) -> None:
        self.scene = scene
        self.intrinsics = scene.camera_intrinsics
        self.noise = noise
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.camera_id = scene.model.camera(CAMERA_NAME).id
        self._object_of_geom = scene.geom_object.astype(np.int32)
        """Each geom's object (-1: none)."""
        self.render_seconds = 0.0
        """Wall seconds spent rendering (for the speed benchmark)."""
        self.noise_seconds = 0.0
        """Wall seconds spent drawing the depth noise (for the speed benchmark, which counts it as overhead)."""
        try:
            self.renderer = mujoco.Renderer(scene.model, height=self.intrinsics.height, width=self.intrinsics.width)
        except Exception as exc:  # GL failures surface as several exception types
            raise gl.rendering_failed(exc) from exc

    def pose(self) -> np.ndarray:
        """world_from_camera (4 x 4), OpenCV axes."""
        data = self.scene.data
        transform = np.eye(4)
        transform[:3, :3] = data.cam_xmat[self.camera_id].reshape(3, 3) @ _OPENCV_FROM_MUJOCO_CAMERA
        transform[:3, 3] = data.cam_xpos[self.camera_id]
        return transform

    def _render(self, depth: bool = False, ids: bool = False) -> np.ndarray:
        """One frame: colour, depth (``depth``), or each pixel's segmentation id as a colour (``ids``)."""
        start = time.perf_counter()
        self.renderer.update_scene(self.scene.data, camera=self.camera_id)
        flags = self.renderer.scene.flags
        before = flags[_ID_COLOURS].copy()
        if depth:
            self.renderer.enable_depth_rendering()
        if ids:
            flags[_ID_COLOURS] = 1
        try:
            return self.renderer.render()
        finally:
            self.renderer.disable_depth_rendering()
            flags[_ID_COLOURS] = before
            self.render_seconds += time.perf_counter() - start

    def rgb(self) -> np.ndarray:
        return self._render()

    def depth(self, rng: np.random.Generator | None = None, clean: bool = False) -> np.ndarray:
        """Metres along the optical axis (the renderer linearises the depth buffer), with the noise
        model's error drawn from ``rng`` (default: the camera's own generator); ``clean``: without
        noise (ground truth only)."""
        depth = self._render(depth=True).astype(np.float32)
        return depth if clean else self._sensed(depth, rng)

    def _sensed(self, depth: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """The rendered ``depth`` as the sensor reports it (itself without a noise model)."""
        if self.noise is None:
            return depth
        start = time.perf_counter()
        noisy = self.noise.apply(depth, self.rng if rng is None else rng)
        self.noise_seconds += time.perf_counter() - start
        return noisy

    def observe(self, rgb: bool = True, rng: np.random.Generator | None = None) -> Observation:
        """What a policy receives. ``rgb=False`` skips the colour render for depth-only policies;
        ``rng`` draws the depth noise (a runner passes one per step, so a resumed run draws the same)."""
        return self.observe_with_clean_depth(rgb, rng)[0]

    def observe_with_clean_depth(self, rgb: bool = True,
                                 rng: np.random.Generator | None = None) -> tuple[Observation, np.ndarray]:
        """:meth:`observe`, and the same render's depth without noise (ground truth only): one depth
        render for both."""
        self.scene.update_positions()
        height, width = self.intrinsics.height, self.intrinsics.width
        colour = self.rgb() if rgb else np.zeros((height, width, 3), np.uint8)
        clean = self._render(depth=True).astype(np.float32)
        return Observation(colour, self._sensed(clean, rng), self.intrinsics, self.pose(), self.scene.time), clean

    def segmentation(self) -> np.ndarray:
        """(H, W) object index per pixel, -1 for everything that is not an object (ground truth only).

        Rendered in segmentation colours and read through one table from a pixel's id to its object. The
        renderer's own segmentation mode builds an (H, W, 2) image of ids and types first, which cost as
        much again as the render (the same result, tested)."""
        colours = self._render(ids=True)
        scene = self.renderer.scene
        object_of_id = np.full(scene.ngeom + 1, -1, np.int32)
        for geom in scene.geoms[:scene.ngeom]:
            if geom.segid >= 0 and geom.objtype == _GEOM and geom.objid >= 0:
                object_of_id[geom.segid + 1] = self._object_of_geom[geom.objid]
        ids = colours[..., 0].astype(np.int32)
        ids |= colours[..., 1].astype(np.int32) << 8
        ids |= colours[..., 2].astype(np.int32) << 16
        return object_of_id[ids]

    def close(self) -> None:
        self.renderer.close()
