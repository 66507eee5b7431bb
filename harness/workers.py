"""The one process pool: sets of a run, dataset scenes and asset decompositions all run in it.

Workers are spawned, never forked: CoACD and the GL libraries start threads, and a forked child of
a process with threads can deadlock; a spawned child also starts with no MuJoCo or torch state of
the parent's, so results do not depend on the number of workers.
"""

from __future__ import annotations

import multiprocessing
from concurrent.futures import ProcessPoolExecutor

from harness.allocator import keep_freed_memory


def worker_pool(workers: int, keep_memory: bool = False) -> ProcessPoolExecutor:
    """``workers`` spawned processes. ``keep_memory``: each worker keeps freed blocks in its heap
    (:func:`harness.allocator.keep_freed_memory`), for work that allocates and frees large images
    every step, as trial sets do."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=keep_freed_memory if keep_memory else None)
