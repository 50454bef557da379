"""Progress lines with an estimate of the time left ("3/9 done, 12 min elapsed, ~24 min left")."""

from __future__ import annotations

import time


def fmt_duration(s: float) -> str:
    """A duration in s as '45 s', '12 min' or '2.3 h'."""
    if s < 100:
        return f"{s:.0f} s"
    if s < 5400:
        return f"{s / 60:.0f} min"
    return f"{s / 3600:.1f} h"


class Eta:
    """Counts finished items of ``total`` and estimates the time left from the mean time per item
    (``workers`` items run at once: the estimate divides the remaining work among them)."""

    def __init__(self, total: int, workers: int = 1, clock=time.monotonic):
        if total < 1 or workers < 1:
            raise ValueError(f"Eta: total and workers must be >= 1, got {total}, {workers}")
        self.total, self.workers, self.clock = int(total), int(workers), clock
        self.t0 = clock()
        self.done = 0

    def step(self, n: int = 1) -> str:
        """Count ``n`` finished items; returns the progress text."""
        self.done = min(self.total, self.done + n)
        return self.text()

    def left_s(self) -> float | None:
        """Estimated seconds left (None before the first item finished)."""
        if self.done == 0:
            return None
        per = (self.clock() - self.t0) / self.done
        return per * (self.total - self.done)

    def text(self) -> str:
        el = self.clock() - self.t0
        left = self.left_s()
        tail = "" if left is None or self.done == self.total else f", ~{fmt_duration(left)} left"
        return f"{self.done}/{self.total} done, {fmt_duration(el)} elapsed{tail}"
