"""Per-stage latency of the live loop: median and p99 in milliseconds (pure)."""

from __future__ import annotations

import math
from collections import defaultdict, deque

import numpy as np

__all__ = ["STAGES", "RunningQuantiles", "StageTimes", "summarize"]

#: ``wait`` (a real-time source waiting for the next frame) is not part of ``total``.
STAGES = ("wait", "capture", "extract", "policy", "robot", "record", "total")

#: Frames the live status line's p99 is taken over (10 s at 10 fps).
RECENT = 100


def summarize(values_ms) -> dict:
    """``{median_ms, p99_ms, n}`` of a list of milliseconds (zeros for none)."""
    a = np.asarray(values_ms, dtype=float)
    if a.size == 0:
        return {"median_ms": 0.0, "p99_ms": 0.0, "n": 0}
    return {"median_ms": round(float(np.median(a)), 3),
            "p99_ms": round(float(np.percentile(a, 99)), 3), "n": int(a.size)}  # fmt: skip


class RunningQuantiles:
    """Median and p99 of any number of milliseconds in constant memory.

    Counts in log-spaced bins 1 % wide from 1 µs (below: one bin, zeros
    included), and the exact smallest and largest value: a quantile is its
    bin's middle, within 0.5 % of the exact one and never outside the values
    seen. A station runs for hours: 10 fps × 8 h kept as a list per stage
    grew by over 50 MB.
    """

    LOW_MS, RATIO, BINS = 1e-3, 1.01, 2400  # the last bin: 1e-3 * 1.01**2400 ms = 6 h and more

    def __init__(self):
        self.counts = np.zeros(self.BINS + 1, dtype=np.int64)
        self.n, self.lo, self.hi = 0, math.inf, -math.inf

    def add(self, ms: float) -> None:
        self.n += 1
        self.lo, self.hi = min(self.lo, ms), max(self.hi, ms)
        k = 0 if ms < self.LOW_MS else int(math.log(ms / self.LOW_MS) / math.log(self.RATIO)) + 1
        self.counts[min(k, self.BINS)] += 1

    def quantile(self, q: float) -> float:
        """The ``q`` quantile (0..1); 0 for no values."""
        if self.n == 0:
            return 0.0
        rank = int(round(q * (self.n - 1)))  # 0-based index of the value
        k = int(np.searchsorted(np.cumsum(self.counts), rank + 1))
        middle = 0.0 if k == 0 else self.LOW_MS * self.RATIO ** (k - 0.5)
        return min(max(middle, self.lo), self.hi)

    def summary(self) -> dict:
        """``{median_ms, p99_ms, n}``, as :func:`summarize` gives for a list."""
        return {"median_ms": round(self.quantile(0.5), 3), "p99_ms": round(self.quantile(0.99), 3),
                "n": self.n}  # fmt: skip


class StageTimes:
    """Milliseconds per stage: for the whole run (:class:`RunningQuantiles`), the current
    window (``latency`` records) and the last :data:`RECENT` frames (the status line)."""

    def __init__(self):
        self.all: dict[str, RunningQuantiles] = defaultdict(RunningQuantiles)
        self.window: dict[str, list[float]] = defaultdict(list)
        self.recent: dict[str, deque] = defaultdict(lambda: deque(maxlen=RECENT))

    def add(self, stage: str, ms: float) -> None:
        self.all[stage].add(ms)
        self.window[stage].append(ms)
        self.recent[stage].append(ms)

    def recent_p99(self, stage: str) -> float:
        """p99 of the last :data:`RECENT` values of ``stage`` (0 for none)."""
        return summarize(self.recent[stage])["p99_ms"]

    def take_window(self) -> dict:
        """Summaries of the window since the last call, then a fresh window."""
        out = {s: summarize(v) for s, v in self.window.items()}
        self.window = defaultdict(list)
        return out

    def totals(self) -> dict:
        """Summaries of the whole run."""
        return {s: v.summary() for s, v in self.all.items()}
