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
        """One PNG: the last frame of every phase, left to right, each labelled with its phase."""
        from PIL import Image, ImageDraw

        path.parent.mkdir(parents=True, exist_ok=True)
        frames = []
        for phase, frame in self.phase_frames.items():
            image = Image.fromarray(frame)
            draw = ImageDraw.Draw(image)
            draw.rectangle([0, 0, 8 + 7 * len(phase), 18], fill=(255, 255, 255))
            draw.text((4, 4), phase, fill=(0, 0, 0))
            frames.append(np.asarray(image))
        Image.fromarray(np.concatenate(frames, axis=1)).save(path)
        return path
