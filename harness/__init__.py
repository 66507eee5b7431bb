"""Grasp-trial harness: replays grasp-detection papers' robot trials in MuJoCo physics."""

from harness import arithmetic as _arithmetic

# NumPy and OpenBLAS choose their kernels when they load, so the pins come before anything imports them.
_arithmetic.configure()

from harness import gl as _gl  # noqa: E402

# MuJoCo reads MUJOCO_GL at its first import, so the backend is chosen before any submodule imports it.
_gl.configure()

__version__ = "0.1.0"
