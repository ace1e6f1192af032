"""Progress of long work, as the library reports it and a terminal shows it.

Library functions take ``progress: Progress | None`` and call ``progress(stage, done, total)``
(``total`` 0 = a stage of unknown length). :class:`TerminalBar` draws one line on stderr and
only on a terminal; with ``--json`` or output to a pipe nothing is drawn.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

Progress = Callable[[str, int, int], None]


class TerminalBar:
    """``  reading demo  [##########..........]  104/207  3.1 s`` on one rewritten stderr line."""

    WIDTH = 24

    def __init__(self, stream: TextIO | None = None, *, min_interval_s: float = 0.1):
        self.stream = stream or sys.stderr
        self.min_interval_s = min_interval_s
        self._stage: str | None = None
        self._t0 = time.perf_counter()
        self._last = 0.0

    def __call__(self, stage: str, done: int, total: int) -> None:
        now = time.perf_counter()
        if stage != self._stage:
            self._finish_line()
            self._stage, self._t0 = stage, now
        elif now - self._last < self.min_interval_s and done < total:
            return
        self._last = now
        if total > 0:
            fill = int(self.WIDTH * min(done, total) / total)
            bar = f"[{'#' * fill}{'.' * (self.WIDTH - fill)}] {done}/{total}"
        else:
            bar = "…"
        self.stream.write(f"\r  {stage}  {bar}  {now - self._t0:.1f} s\x1b[K")
        self.stream.flush()

    def _finish_line(self) -> None:
        if self._stage is not None:
            self.stream.write("\n")
            self.stream.flush()

    def close(self) -> None:
        self._finish_line()
        self._stage = None


def terminal_bar(quiet: bool = False) -> TerminalBar | None:
    """A bar when stderr is a terminal and output is not ``--json``; else ``None`` (draw nothing)."""
    return None if quiet or not sys.stderr.isatty() else TerminalBar()


def report(progress: Progress | None, stage: str, done: int, total: int) -> None:
    """Call ``progress`` if there is one (so library code needs no ``if`` at every step)."""
    if progress is not None:
        progress(stage, done, total)
