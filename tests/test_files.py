"""The one atomic write: a file is the old one or the new one, never half of either, and no litter."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from harness.files import atomic_write


def _litter(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_bytes_text_and_a_stream_writer_each_replace_the_file(tmp_path: Path):
    path = tmp_path / "deep" / "er" / "file.bin"  # missing folders are made
    atomic_write(path, b"\x00\x01")
    assert path.read_bytes() == b"\x00\x01"
    atomic_write(path, "grüße\n")
    assert path.read_text(encoding="utf-8") == "grüße\n"
    atomic_write(path, lambda stream: np.savez(stream, a=np.arange(3)))
    with np.load(path) as data:
        np.testing.assert_array_equal(data["a"], np.arange(3))
    assert _litter(path.parent) == []


def test_a_failure_mid_write_leaves_the_old_file_intact_and_no_temporary_file(tmp_path: Path):
    path = tmp_path / "checkpoint.npz"
    atomic_write(path, b"old contents")

    def half_then_fail(stream) -> None:
        stream.write(b"new contents, first half")
        stream.flush()
        raise OSError(28, "No space left on device")

    with pytest.raises(OSError, match="No space left"):
        atomic_write(path, half_then_fail)
    assert path.read_bytes() == b"old contents"
    assert _litter(tmp_path) == []


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_a_failing_fsync_or_rename_leaves_the_old_file_and_no_temporary_file(tmp_path: Path, monkeypatch, failing):
    path = tmp_path / "summary.csv"
    atomic_write(path, "old\n")

    def fail(*args, **kwargs):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(os, failing, fail)
    with pytest.raises(OSError, match="Input/output"):
        atomic_write(path, "new\n")
    monkeypatch.undo()
    assert path.read_text() == "old\n"
    assert _litter(tmp_path) == []


def test_an_interrupt_mid_write_also_cleans_up(tmp_path: Path):
    path = tmp_path / "trials.csv"
    path.write_text("old\n")

    def interrupted(stream) -> None:
        stream.write(b"partial")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, interrupted)
    assert path.read_text() == "old\n"
    assert _litter(tmp_path) == []


def test_the_new_file_has_the_usual_permissions_not_owner_only(tmp_path: Path):
    previous = os.umask(0o022)
    try:
        path = atomic_write(tmp_path / "manifest.json", "{}")
    finally:
        os.umask(previous)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
