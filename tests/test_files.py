"""The one atomic write: a file is the old one or the new one, never half of either, and no litter."""

from __future__ import annotations

import os
import stat
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from harness.files import OrderedWrites, atomic_write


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


def test_ordered_writes_land_in_order_and_close_waits_for_them(tmp_path: Path):
    log = tmp_path / "log"
    writes = OrderedWrites(backlog=1)

    def append(index: int) -> None:
        with log.open("a") as stream:
            stream.write(f"{index}\n")

    for index in range(50):
        writes.submit(lambda index=index: append(index))
    writes.close()
    assert log.read_text().split() == [str(i) for i in range(50)]


def test_a_failed_write_stops_the_writes_after_it_and_is_raised_by_the_next_submit_or_close(tmp_path: Path):
    done: list[int] = []

    def fail() -> None:
        raise OSError(28, "No space left on device")

    gate = threading.Event()
    writes = OrderedWrites()
    writes.submit(lambda: (gate.wait(), done.append(1)))
    writes.submit(fail)
    writes.submit(lambda: done.append(3))  # handed over before the failure: never runs
    gate.set()
    with pytest.raises(OSError, match="No space left"):
        writes.close()
    assert done == [1]
    writes = OrderedWrites()
    writes.submit(fail)
    with pytest.raises(OSError, match="No space left"):
        for _ in range(100):  # raised by the first submit after the failed write has run
            writes.submit(lambda: done.append(4))
            time.sleep(0.01)
    writes.close(raise_error=False)
    assert done == [1]
