"""Progress bars for long work: redrawn in place on a terminal, and a line now and then in a log.

A terminal's bar overwrites itself ten times a second; written to a file or a pipe (a cluster job, CI,
``nohup``) every redraw stays, and a Table V run's log grew to a fifth of a megabyte of them.
"""

from __future__ import annotations

import sys

from tqdm import tqdm

LOG_EVERY_S = 15.0
"""How often a bar writes a line where standard error is not a terminal."""


class _Bar(tqdm):
    """A tqdm bar whose postfix waits for the next refresh: tqdm's own redraws the bar at once, so a
    loss set every batch wrote a line per batch into a training log."""

    def set_postfix(self, ordered_dict=None, refresh=False, **kwargs) -> None:
        super().set_postfix(ordered_dict, refresh, **kwargs)

    def set_postfix_str(self, s="", refresh=False) -> None:
        super().set_postfix_str(s, refresh)


def progress_bar(iterable=None, **options) -> tqdm:
    """A tqdm bar (``options`` as tqdm's) that refreshes every :data:`LOG_EVERY_S` seconds unless
    standard error is a terminal; its postfix is shown at the next refresh."""
    if not sys.stderr.isatty():
        options.setdefault("mininterval", LOG_EVERY_S)
    return _Bar(iterable, **options)
