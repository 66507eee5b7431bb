"""Progress bars: redrawn in place on a terminal, seldom in a log."""

from __future__ import annotations

import io
import sys
import time

from harness.progress import LOG_EVERY_S, progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_in_a_log_refreshes_every_interval_and_on_a_terminal_as_tqdm_does(monkeypatch):
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    with progress_bar(total=3) as bar:
        assert bar.mininterval == LOG_EVERY_S
    monkeypatch.setattr(sys, "stderr", _Terminal())
    with progress_bar(total=3) as bar:
        assert bar.mininterval < 1
    with progress_bar(total=3, mininterval=2.0) as bar:
        assert bar.mininterval == 2.0


def _redraws(stream: io.StringIO, monkeypatch, postfix: bool = False) -> int:
    """Redraws of a bar over 20 steps 20 ms apart, written where standard error is ``stream``; with
    ``postfix``, each step sets it, as training's loss does."""
    monkeypatch.setattr(sys, "stderr", stream)
    with progress_bar(range(20), file=stream, miniters=1) as steps:
        for step in steps:
            time.sleep(0.02)
            if postfix:
                steps.set_postfix(loss=f"{step:.4f}")
                steps.set_postfix_str(f"step {step}")
    assert "20/20" in stream.getvalue()
    return stream.getvalue().count("\r")


def test_a_bar_in_a_log_writes_its_first_and_last_state_where_a_terminal_redraws_as_it_goes(monkeypatch):
    assert _redraws(io.StringIO(), monkeypatch) <= 3 < _redraws(_Terminal(), monkeypatch)


def test_a_postfix_set_every_step_waits_for_the_bars_refresh_in_a_log(monkeypatch):
    log = io.StringIO()
    assert _redraws(log, monkeypatch, postfix=True) <= 3
    assert "step 19" in log.getvalue()  # the last postfix is shown when the bar closes
