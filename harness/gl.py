"""Headless OpenGL backend selection for MuJoCo rendering.

MuJoCo and dm_control read ``MUJOCO_GL`` once, when they are first imported, so the
choice is made when :mod:`harness` is imported, before either of them. EGL is
preferred (Mesa's llvmpipe works without a display); OSMesa is the fallback.
"""

from __future__ import annotations

import ctypes.util
import os

from harness.contract import RenderingError

_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}
INSTALL_HINT = (
    "no headless OpenGL library was found. Install Mesa's EGL "
    "(Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri) or OSMesa "
    "(apt-get install libosmesa6), or set MUJOCO_GL to a backend that works here."
)


def choose_backend() -> str | None:
    """The backend to use: ``MUJOCO_GL`` if set, else the first whose library loads."""
    chosen = os.environ.get("MUJOCO_GL")
    if chosen:
        return chosen
    for backend, library in _LIBRARIES.items():
        if ctypes.util.find_library(library):
            return backend
    return None


_LATE = False
"""True when MuJoCo was imported before the backend was chosen (then it may be using another one)."""


def configure() -> str | None:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) for this process and its children."""
    global _LATE
    import sys

    _LATE = "mujoco" in sys.modules and not os.environ.get("MUJOCO_GL")
    backend = choose_backend()
    if backend is not None:
        os.environ["MUJOCO_GL"] = backend
        if backend in _LIBRARIES:
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def rendering_failed(cause: BaseException) -> RenderingError:
    """The error to raise when a renderer cannot be created, saying what to install."""
    backend = os.environ.get("MUJOCO_GL", "<unset>")
    if _LATE:
        return RenderingError(
            f"MuJoCo could not render ({cause}): mujoco was imported before harness, so it did not see "
            f"MUJOCO_GL={backend}. Import harness first, or set MUJOCO_GL={backend} in the environment."
        )
    return RenderingError(f"MuJoCo could not render with MUJOCO_GL={backend} ({cause}); {INSTALL_HINT}")
