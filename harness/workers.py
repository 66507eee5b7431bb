"""The one process pool: sets of a run, dataset scenes and asset decompositions all run in it.

Workers are spawned, never forked: CoACD and the GL libraries start threads, and a forked child of
a process with threads can deadlock; a spawned child also starts with no MuJoCo or torch state of
the parent's, so results do not depend on the number of workers.
"""

from __future__ import annotations

import multiprocessing
import os
import threading
import time
from concurrent.futures import ProcessPoolExecutor

from harness.allocator import keep_freed_memory

PARENT_CHECK_S = 0.5
"""How often a worker looks whether the process that started it is still there."""


def worker_pool(workers: int, keep_memory: bool = False) -> ProcessPoolExecutor:
    """``workers`` spawned processes. ``keep_memory``: each worker keeps freed blocks in its heap
    (:func:`harness.allocator.keep_freed_memory`), for work that allocates and frees large images
    every step, as trial sets do. A worker whose parent is gone (killed, not interrupted) exits
    within :data:`PARENT_CHECK_S`: left running, it would go on writing the run's sets beside the
    workers of a ``--resume``."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker, initargs=(os.getpid(), keep_memory))


def _start_worker(parent: int, keep_memory: bool) -> None:
    if keep_memory:
        keep_freed_memory()
    threading.Thread(target=_exit_with_parent, args=(parent,), name="parent-watch", daemon=True).start()


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_CHECK_S)
    os._exit(1)  # what was written is whole (atomic checkpoints, whole rows); the resume replays the rest
