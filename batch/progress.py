# SPDX-License-Identifier: GPL-3.0-or-later
"""The batch's progress on stderr: shots done of the total, failed, time elapsed and an estimate of the time left.

`Progress(total)` is a callable taking each finished shot's report, so the local pool and the Dask path both call
it as shots end. On a terminal it keeps one line up to date (rewritten in place) and prints each failure above it;
otherwise (a log file, a farm's output) it prints one plain line per finished shot. Standard library only.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


def clock_text(seconds: float) -> str:
    """0:42, 12:05, 1:02:03."""
    seconds = max(0, int(round(seconds)))
    hours, rest = divmod(seconds, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """Call with each finished shot's report; `close()` once the batch is over (ends the terminal line)."""

    def __init__(self, total: int, stream: TextIO | None = None, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic):
        self.total = int(total)
        self.stream = sys.stderr if stream is None else stream
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty and isatty())
        self.tty = tty
        self.clock = clock
        self.start = clock()
        self.done = 0
        self.failed = 0
        self._drawn = False

    def estimate(self) -> float | None:
        """Seconds left at the rate shots have finished so far (None before the first one)."""
        if not self.done:
            return None
        return (self.clock() - self.start) / self.done * (self.total - self.done)

    def line(self) -> str:
        left = self.estimate()
        left_text = "time left unknown" if left is None else f"about {clock_text(left)} left"
        return (f"shots {self.done}/{self.total} done, {self.failed} failed, "
                f"{clock_text(self.clock() - self.start)} elapsed, {left_text}")

    def __call__(self, report: dict) -> None:
        self.done += 1
        failed = not report.get("ok")
        self.failed += failed
        note = ""
        if failed:
            errors = report.get("errors") or ["failed"]
            first = str(errors[0]).splitlines()[0] if str(errors[0]).strip() else "failed"
            note = f"FAILED {report.get('shot')}: {first}"
        if self.tty:
            if note:
                self.stream.write("\r\x1b[K" + note + "\n")
            self.stream.write("\r\x1b[K" + self.line())
            self._drawn = True
        else:
            if note:
                self.stream.write(note + "\n")
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False
