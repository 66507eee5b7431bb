"""The one way the harness writes a file that must never be seen half-written.

Checkpoints, result tables, manifests, dataset scenes, training states and the asset cache are
read back by a resume, a report or another worker; a kill, a crash or a full disk in the middle of
a write must leave either the old file or the new one, never a torn one, and no litter beside it.
"""

from __future__ import annotations

import os
import secrets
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
