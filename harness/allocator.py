"""glibc's malloc, told to keep the large blocks that every step frees and allocates again.

Each step allocates tens of megabytes and frees them (rendered images, height maps, network
activations). Above its mmap threshold glibc hands such blocks back to the kernel at once, so the
next step page-faults them in afresh: measured on a 10-object AFFGA-Net set, 22 k page faults per
step and a third of the network's CPU time. Kept in the heap, the same blocks are reused, at the
same peak memory (measured). Elsewhere than glibc this does nothing.
"""

from __future__ import annotations

import ctypes
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory(threshold_bytes: int = 512 * 2**20) -> bool:
    """Serve blocks up to ``threshold_bytes`` from the heap and do not trim it; True if applied."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, threshold_bytes)) and bool(mallopt(_M_TRIM_THRESHOLD, 2 * threshold_bytes))
