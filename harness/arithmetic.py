"""The same floating point on every x86-64 CPU with AVX2: NumPy's and OpenBLAS's CPU dispatch held there.

NumPy's universal functions and the OpenBLAS that NumPy and SciPy ship choose their kernels by the CPU
when they load: a CPU with AVX-512 takes other code than one with AVX2 alone, and the last bits differ.
The oracle's choices are near-tied often enough that those bits change which grasp it takes, and a pile
diverges from there: on one machine, the oracle's parallel-jaw known 5-object pile took 207 steps with
OpenBLAS's Haswell kernels (what an AVX2 CPU gets) and 205 with its Sandybridge ones. Holding both
libraries at the AVX2 level, as they load, gives every such CPU the same kernels.

Both read their settings once, when they load, so :func:`configure` runs when :mod:`harness` is imported.
Where NumPy was loaded first without them, its kernels are already chosen: the pins are then left off, in
this process and in the workers it spawns, so that a run's rows do not depend on how many workers it has.
A worker whose parent pinned inherits the pins with its environment, whatever it loads first. The networks'
arithmetic (torch's kernels) is not held: it decides bfloat16's speed, and a network's tables stay its CPU's.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import MutableMapping
from pathlib import Path

PINS = {"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
"""OpenBLAS's kernels for AVX2 with FMA (Haswell's), and NumPy without its AVX-512 dispatch targets."""
NEEDED_FLAGS = frozenset({"avx2", "fma"})
"""What the pinned kernels execute: a CPU without them keeps its own."""
NATIVE = "HARNESS_NATIVE_ARITHMETIC"
"""Set to 1 to leave the libraries' own choice (the workers of a process that could not pin inherit it)."""
REPORTED_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16")
"""The CPU flags a manifest records: what the libraries' and torch's kernels choose by."""

_state: dict = {}


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The CPU's feature flags where Linux lists them; empty elsewhere."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    line = next((line for line in text.splitlines() if line.startswith("flags")), "")
    return frozenset(line.partition(":")[2].split())


def pin(environ: MutableMapping[str, str], flags: frozenset[str], machine: str, numpy_loaded: bool) -> dict:
    """Set the pins in ``environ`` where the user has not set them, and say what was done."""
    if environ.get(NATIVE) == "1":
        return {"pinned": False, "why": f"{NATIVE}=1"}
    if machine not in ("x86_64", "AMD64") or not flags >= NEEDED_FLAGS:
        return {"pinned": False, "why": "not an x86-64 CPU with AVX2 and FMA"}
    if numpy_loaded and not environ.keys() >= PINS.keys():  # with them, it loaded pinned (a parent set them)
        environ[NATIVE] = "1"
        return {"pinned": False, "why": "numpy was imported before harness"}
    for name, value in PINS.items():
        environ.setdefault(name, value)
    return {"pinned": True, "settings": {name: environ[name] for name in PINS}}


def configure() -> None:
    """Pin this process's environment (see :func:`pin`), before NumPy loads if it has not."""
    flags = cpu_flags()
    _state.clear()
    _state.update(pin(os.environ, flags, platform.machine(), "numpy" in sys.modules))
    _state["cpu_flags"] = [flag for flag in REPORTED_FLAGS if flag in flags]


def describe() -> dict:
    """For a manifest: whether this process's arithmetic is held, and the flags its CPU has."""
    return dict(_state)
