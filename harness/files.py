"""The one way the harness writes a file that must never be seen half-written.

Checkpoints, result tables, manifests, dataset scenes, training states and the asset cache are
read back by a resume, a report or another worker; a kill, a crash or a full disk in the middle of
a write must leave either the old file or the new one, never a torn one, and no litter beside it.
"""

from __future__ import annotations

import os
import queue
import secrets
import threading
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

Writer = Callable[[BinaryIO], object]
"""Writes the content into an open binary stream (``np.savez``, ``torch.save``, ...)."""


def _open_temporary(folder: Path, name: str) -> tuple[int, Path]:
    """A new file beside the target (same file system, so the rename is atomic), created with the
    usual permissions (``0o666`` less the umask), not ``mkstemp``'s owner-only ones."""
    while True:
        tmp = folder / f".{name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), tmp
        except FileExistsError:
            continue


def atomic_write(path: Path | str, data: bytes | str | Writer) -> Path:
    """Replace ``path`` with ``data`` (bytes, UTF-8 text, or a function that writes into a stream).

    The content goes to a temporary file in the same folder, is flushed and fsynced, then renamed
    over ``path``. On any failure (including ``KeyboardInterrupt``) the temporary file is removed
    and the old ``path``, if any, is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, tmp = _open_temporary(path.parent, path.name)
    try:
        with os.fdopen(handle, "wb") as stream:
            if callable(data):
                data(stream)
            else:
                stream.write(data.encode() if isinstance(data, str) else data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


class OrderedWrites:
    """File writes done one after another on a thread of their own, so that the caller computes on
    while the disk confirms (``fsync``): a set's checkpoint and row are written so, in the order
    handed over.

    At most ``backlog`` writes wait; :meth:`submit` then waits for room. The first write that fails
    stops every write after it (a row must never land without the checkpoint before it), and its
    error is raised by the next :meth:`submit` or by :meth:`close`, which waits for the writes
    handed over first.
    """

    def __init__(self, backlog: int = 2) -> None:
        self._jobs: queue.Queue[Callable[[], object] | None] = queue.Queue(backlog)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="ordered-writes", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (job := self._jobs.get()) is not None:
            if self._error is None:
                try:
                    job()
                except BaseException as exc:  # handed to the caller's thread, which raises it
                    self._error = exc

    def submit(self, job: Callable[[], object]) -> None:
        self._raise()
        self._jobs.put(job)

    def close(self, raise_error: bool = True) -> None:
        """Wait for every write handed over; ``raise_error=False`` when the caller is already failing."""
        if self._thread.is_alive():
            self._jobs.put(None)
            self._thread.join()
        if raise_error:
            self._raise()

    def __enter__(self) -> OrderedWrites:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        """Closes: what was handed over still lands when the block fails (for a resume), and the block's own
        error is the one raised."""
        self.close(raise_error=kind is None)

    def _raise(self) -> None:
        if self._error is not None:
            raise self._error
