"""Per-stage latency of the live loop: median and p99 in milliseconds (pure)."""

from __future__ import annotations

from collections import defaultdict, deque

import numpy as np

__all__ = ["STAGES", "StageTimes", "summarize"]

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


class StageTimes:
    """Milliseconds per stage, kept for the whole run and for the current window."""

    def __init__(self):
        self.all: dict[str, list[float]] = defaultdict(list)
        self.window: dict[str, list[float]] = defaultdict(list)
        self.recent: dict[str, deque] = defaultdict(lambda: deque(maxlen=RECENT))

    def add(self, stage: str, ms: float) -> None:
        self.all[stage].append(ms)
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
        return {s: summarize(v) for s, v in self.all.items()}
