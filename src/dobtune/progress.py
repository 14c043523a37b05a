"""The progress line of a run (points or bounds done of total, ETA) on stderr."""
from __future__ import annotations

import math
import sys
import time


class Progress:
    """A progress line on stderr: points done of total, the current point, ETA.

    The ETA is the mean time of the points computed in this run times the points left: cached
    points (finished earlier) take no time and are not counted in the rate. ``clock`` (default
    ``time.perf_counter``) is injectable for tests.
    """

    def __init__(self, total, stream=None, enabled=True, clock=None):
        self.clock = clock or time.perf_counter
        self.total, self.done, self.cached = total, 0, 0
        self.t0 = self.t_rate = self.clock()  # t_rate: when computing (not reading cache) began
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()

    def eta(self):
        """Seconds left (None before any point was computed in this run)."""
        computed = self.done - self.cached
        if computed <= 0:
            return None if self.done < self.total else 0.0
        return (self.clock() - self.t_rate) / computed * (self.total - self.done)

    def start_done(self, label, k, n, result):
        """A line for a finished start inside a tuned point: start k of n, objective, seconds."""
        if not self.enabled:
            return
        obj = f"{result.objective:.5g}" if math.isfinite(result.objective) else "-"
        tail = f", objective {obj}, {result.seconds:.1f} s"
        head = f"  {_shorten(label, 40)}: start {k} of {n} done: "
        print(head + _shorten(result.status, LINE_WIDTH - len(head) - len(tail)) + tail, file=self.stream,
              flush=True)

    def _bar(self, width=24):
        frac = self.done / self.total if self.total else 1.0
        n = int(round(frac * width))
        return "[" + "#" * n + "-" * (width - n) + "]"

    def update(self, label, status, skipped=False):
        self.done += 1
        if skipped:
            self.cached += 1
            if self.done == self.cached:  # nothing computed yet: the rate clock starts after it
                self.t_rate = self.clock()
        if not self.enabled:
            return
        elapsed = self.clock() - self.t0
        eta = self.eta()
        what = "cached" if skipped else status
        count = f" {self.done}/{self.total} "
        tail = f": {what}  elapsed {elapsed:.0f} s, ETA {'?' if eta is None else f'{eta:.0f}'} s"
        # a long line narrows the bar first (to 8), then shortens the label
        bar = self._bar(max(8, min(24, LINE_WIDTH - 2 - len(count) - len(label) - len(tail))))
        room = LINE_WIDTH - len(bar) - len(count) - len(tail)
        print(bar + count + _shorten(label, room) + tail, file=self.stream, flush=True)


#: the progress lines keep to a terminal this wide (a long label or status is shortened)
LINE_WIDTH = 100


def _shorten(text, width):
    """``text`` cut to ``width`` characters (at least 12), ending in '...' when cut."""
    width = max(width, 12)
    return text if len(text) <= width else text[:width - 3] + "..."
