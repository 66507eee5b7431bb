"""Grasp-trial harness: replays grasp-detection papers' robot trials in MuJoCo physics."""

from harness import gl as _gl

# MuJoCo reads MUJOCO_GL at its first import, so the backend is chosen before any submodule imports it.
_gl.configure()

__version__ = "0.1.0"
