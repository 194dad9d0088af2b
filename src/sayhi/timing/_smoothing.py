"""Decision smoothing: hysteresis and minimum dwell, as tunable knobs.

A raw decision can flicker between classes from one frame to the next; a
robot that acts on it would start and abort greetings. The smoother keeps
the current action until another class has (a) beaten it by at least
``hysteresis`` in score and (b) done so for ``min_dwell`` consecutive frames.
``Smoothing()`` (dwell 1, hysteresis 0) is the identity: the paper's
protocol. Smoothing only post-processes scores, so it is tuned without
retraining any model.

The smoother starts each interaction from ``wait`` (the robot starts out
waiting), so with a dwell the very first frames cannot switch it to ``speak``
either; without smoothing this is the same as the plain argmax.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.schema import LABELS

__all__ = ["Smoothing", "Smoother", "smooth"]

_WAIT = LABELS.index("wait")


@dataclass(frozen=True)
class Smoothing:
    """Parameters of the smoother.

    Parameters
    ----------
    min_dwell : int
        Frames a new action must keep winning before the decision switches.
    hysteresis : float
        Margin (in score, 0..1) by which it must beat the current action.
    """

    min_dwell: int = 1
    hysteresis: float = 0.0

    def __post_init__(self):
        if int(self.min_dwell) < 1:
            raise ConfigError(f"min_dwell must be at least 1 frame, got {self.min_dwell}")
        if not 0.0 <= self.hysteresis < 1.0:
            raise ConfigError(f"hysteresis must be in [0, 1), got {self.hysteresis}")

    @property
    def is_identity(self) -> bool:
        return self.min_dwell == 1 and self.hysteresis == 0.0


class Smoother:
    """The streaming state machine of :class:`Smoothing`."""

    def __init__(self, smoothing: Smoothing = Smoothing()):
        self.smoothing = smoothing
        self.reset()

    def reset(self) -> None:
        """Start a new interaction from ``wait``."""
        self.current = _WAIT
        self._candidate: int | None = None
        self._count = 0

    def update(self, scores: np.ndarray) -> int:
        """Feed one frame's class scores; return the index of the action to take."""
        best = int(np.argmax(scores))
        if best == self.current:
            self._candidate, self._count = None, 0
            return self.current
        if scores[best] - scores[self.current] < self.smoothing.hysteresis:
            self._candidate, self._count = None, 0
            return self.current
        self._count = self._count + 1 if best == self._candidate else 1
        self._candidate = best
        if self._count >= self.smoothing.min_dwell:
            self.current, self._candidate, self._count = best, None, 0
        return self.current


def smooth(scores: np.ndarray, smoothing: Smoothing = Smoothing()) -> np.ndarray:
    """Smoothed action indices (N,) for a sequence of scores (N, n_classes)."""
    if smoothing.is_identity:
        return np.argmax(scores, axis=1)
    sm = Smoother(smoothing)
    return np.array([sm.update(s) for s in scores], dtype=np.int64)
