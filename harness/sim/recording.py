"""Videos and PNG strips of attempts, rendered from the side camera (never shown to policies)."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from harness import gl
from harness.sim.scene import SIDE_CAMERA_NAME, Scene


class AttemptRecorder:
    """Collects a frame every ``every`` control ticks and the last frame of each phase."""

    def __init__(self, scene: Scene, width: int = 480, height: int = 360, every: int = 4) -> None:
        self.scene, self.every = scene, every
        try:
            self.renderer = mujoco.Renderer(scene.model, height=height, width=width)
        except Exception as exc:
            raise gl.rendering_failed(exc) from exc
        self.camera = scene.model.camera(SIDE_CAMERA_NAME).id
        self.frames: list[np.ndarray] = []
        self.phase_frames: dict[str, np.ndarray] = {}
        self._ticks = 0
        self._phase: str | None = None

    def _frame(self) -> np.ndarray:
        self.renderer.update_scene(self.scene.data, camera=self.camera)
        return self.renderer.render().copy()

    def __call__(self, phase: str) -> None:
        """The executor's per-tick hook."""
        if phase != self._phase and self._phase is not None and self.frames:
            self.phase_frames[self._phase] = self.frames[-1]
        self._phase = phase
        if self._ticks % self.every == 0:
            self.frames.append(self._frame())
        self._ticks += 1

    def finish(self) -> None:
        if self._phase is not None:
            self.phase_frames[self._phase] = self._frame()
        self.renderer.close()

    def save_video(self, path: Path, fps: int = 25) -> Path:
        import imageio.v3 as iio

        path.parent.mkdir(parents=True, exist_ok=True)
        iio.imwrite(path, np.stack(self.frames), fps=fps, codec="libx264" if path.suffix == ".mp4" else None)
        return path

    def save_strip(self, path: Path) -> Path:
        """One PNG: the last frame of every phase, left to right."""
        from PIL import Image

        path.parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.concatenate(list(self.phase_frames.values()), axis=1)).save(path)
        return path
