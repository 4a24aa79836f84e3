"""One progress bar for every long piece of work (time-domain runs, air-engine runs, studies).

A one-line bar on stderr: redrawn in place on a terminal at most four times a second, shown only
once the work has taken ``delay`` seconds; on a pipe or file one line per tenth of the work, so a log
stays short.  The caller gives the fraction done and a short text (elapsed time and the estimate of
what is left are added)::

    bar = Progress(total, label="simulating", enabled=True)
    for k in ...:
        bar.update(k, f"t = {t:.2f} s")
    bar.close()
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "hms"]


def hms(seconds: float) -> str:
    """``"1:02:03"``, ``"2:03"`` or ``"3.4 s"``."""
    s = max(0.0, float(seconds))
    if s < 60:
        return f"{s:.1f} s"
    m, sec = divmod(int(round(s)), 60)
    h, m = divmod(m, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress:
    """Progress of ``total`` units of work (steps, seconds of simulated time, cases)."""

    def __init__(self, total: float, *, label: str, enabled: bool = True, delay: float = 1.0,
                 stream: TextIO | None = None) -> None:
        self.total = total if total > 0 else 1.0
        self.label = label
        self.enabled = enabled
        self.delay = delay
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self.last = -1.0
        self.shown = False
        self._decile = -1
        self._width = 0

    def update(self, done: float, text: str = "", *, resumed: float = 0.0, force: bool = False) -> None:
        """Draw ``done`` of ``total``; ``resumed`` units were not computed (excluded from the estimate)."""
        if not self.enabled:
            return
        now = time.perf_counter()
        elapsed = now - self.t0
        frac = min(1.0, max(0.0, done / self.total))
        if not force:
            if elapsed < self.delay and frac < 1.0:
                return
            if self.tty and now - self.last < 0.25 and frac < 1.0:
                return
            if not self.tty and int(frac * 10) == self._decile:
                return
        self.last, self._decile, self.shown = now, int(frac * 10), True
        computed = done - resumed
        eta = (f", {hms(elapsed / computed * (self.total - done))} left"
               if computed > 0.02 * self.total and frac < 1.0 else "")  # no estimate from a first glimpse
        line = (f"  {self.label} [{'#' * int(30 * frac):<30}] {100 * frac:5.1f} %"
                f"{'  ' + text if text else ''}  {hms(elapsed)}{eta}")
        if self.tty:
            self._width = max(self._width, len(line))
            self.stream.write("\r" + line.ljust(self._width))  # blank what a longer line left
        else:
            self.stream.write(line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.shown and self.tty:
            self.stream.write("\n")
            self.stream.flush()
