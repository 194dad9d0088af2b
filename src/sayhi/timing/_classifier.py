"""The timing classifier: forecast the pose, then classify the forecast.

The paper's deployment protocol, frame by frame at 10 fps:

- the first ``L`` (= 10) frames of an interaction are classified directly by
  the action classifier (there is no history to forecast from yet);
- from frame ``L + 1`` on, the forecaster turns the last ``L`` frames into the
  next ``T`` (= 5, half a second), the action classifier scores each forecast
  frame, and the decision is taken on the scores of the forecast (their mean
  by default, or the last forecast frame: ``aggregate="last"``);
- optionally the decisions are smoothed (:class:`Smoothing`).

:meth:`TimingClassifier.step` is the streaming form used live;
:meth:`TimingClassifier.run` computes exactly the same decisions for a whole
recorded interaction in one batch (tests check they agree frame for frame).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError, SchemaError
from sayhi.schema import LABELS, N_FEATURES, PART, absent_columns, with_absent
from sayhi.timing._smoothing import Smoother, Smoothing, smooth

__all__ = ["Decision", "TimingClassifier", "TimingRun"]


@dataclass(frozen=True)
class Decision:
    """What the robot should do at one frame.

    Attributes
    ----------
    action : str
        ``"listen"``, ``"speak"`` or ``"wait"`` (after smoothing).
    scores : ndarray (3,)
        Class scores in ``LABELS`` order (before smoothing).
    frame : int
        Index of the frame in the interaction (0-based).
    forecasted : bool
        False for the first ``L`` frames (classified directly).
    """

    action: str
    scores: np.ndarray
    frame: int
    forecasted: bool

    @property
    def raw_action(self) -> str:
        return LABELS[int(np.argmax(self.scores))]


@dataclass(frozen=True)
class TimingRun:
    """Decisions of a whole interaction: actions (N,) as indices, scores (N, 3)."""

    actions: np.ndarray
    scores: np.ndarray
    forecasted: np.ndarray

    @property
    def labels(self) -> np.ndarray:
        return np.asarray(LABELS, dtype=object)[self.actions]


class TimingClassifier:
    """Streaming forecast-then-classify decisions.

    Parameters
    ----------
    forecaster
        Has ``input_chunk_length`` (L), ``output_chunk_length`` (T) and
        ``predict(windows (B, L, C)) -> (B, T, C)``.
    scorer : callable
        Full feature rows (N, N_FEATURES) -> class scores (N, 3), e.g.
        :class:`sayhi.models.action.ActionScorer`.
    smoothing : Smoothing
    aggregate : {"mean", "last"}
        How the T forecast frames' scores make one decision.
    parts : names, optional
        The feature parts the model was trained with (default: all); the
        other parts' columns of a row are read as absent (0.0), as in training.
    """

    #: it does not decide when to greet a visitor it listens to (the station's listen timeout)
    decides_greeting = False

    def __init__(self, forecaster, scorer, smoothing: Smoothing = Smoothing(),
                 aggregate: str = "mean", parts=tuple(PART)):  # fmt: skip
        if aggregate not in ("mean", "last"):
            raise ConfigError(f"aggregate must be 'mean' or 'last', got {aggregate!r}")
        self.forecaster = forecaster
        self.scorer = scorer
        self.smoothing = smoothing
        self.aggregate = aggregate
        self.parts = tuple(parts)
        self._absent = absent_columns(self.parts)
        self.window = int(forecaster.input_chunk_length)
        self.horizon = int(forecaster.output_chunk_length)
        self.reset()

    def reset(self) -> None:
        """Forget the current interaction (call when a new visitor arrives)."""
        self._history: deque = deque(maxlen=self.window)
        self._smoother = Smoother(self.smoothing)
        self._frame = 0

    def _aggregate(self, scores: np.ndarray) -> np.ndarray:
        # scores: (B, T, 3) -> (B, 3)
        return scores.mean(axis=1) if self.aggregate == "mean" else scores[:, -1]

    def step(self, features: np.ndarray) -> Decision:
        """Take one frame's feature row (N_FEATURES,) and return the decision for it."""
        row = np.asarray(features, dtype=np.float32).reshape(-1)
        if row.shape[0] != N_FEATURES:
            raise SchemaError(f"a frame must have {N_FEATURES} features, got {row.shape[0]}")
        row = with_absent(row, self._absent)
        forecasted = self._frame >= self.window
        if forecasted:
            window = np.stack(self._history)[None]  # -> (1, L, C)
            future = self.forecaster.predict(window)  # -> (1, T, C)
            scores = self.scorer(future.reshape(self.horizon, -1))  # -> (T, 3)
            scores = self._aggregate(scores[None])[0]
        else:
            scores = self.scorer(row[None])[0]
        self._history.append(row)
        action = self._smoother.update(scores)
        decision = Decision(LABELS[action], scores, self._frame, forecasted)
        self._frame += 1
        return decision

    def raw_scores(self, features: np.ndarray, batch: int = 512) -> tuple[np.ndarray, np.ndarray]:
        """Unsmoothed scores (N, 3) of a whole interaction, as ``step`` computes them."""
        x = np.asarray(features, dtype=np.float32)
        if x.ndim != 2 or x.shape[1] != N_FEATURES:
            raise SchemaError(f"features must be (N, {N_FEATURES}), got {x.shape}")
        x = with_absent(x, self._absent)
        n, L, T = len(x), self.window, self.horizon
        scores = np.empty((n, len(LABELS)))
        direct = min(n, L)
        scores[:direct] = self.scorer(x[:direct])
        if n > L:
            # window for frame i >= L is x[i-L : i] -> (n-L, L, C)
            windows = np.lib.stride_tricks.sliding_window_view(x[:-1], L, axis=0)
            windows = windows.transpose(0, 2, 1)  # -> (n-L, L, C)
            for s in range(0, n - L, batch):
                w = np.ascontiguousarray(windows[s : s + batch])
                future = self.forecaster.predict(w)  # -> (B, T, C)
                sc = self.scorer(future.reshape(-1, x.shape[1])).reshape(len(w), T, -1)
                scores[L + s : L + s + len(w)] = self._aggregate(sc)
        forecasted = np.arange(n) >= L
        return scores, forecasted

    def run(self, features: np.ndarray) -> TimingRun:
        """All decisions of a recorded interaction (the same as calling ``step``)."""
        scores, forecasted = self.raw_scores(features)
        return TimingRun(smooth(scores, self.smoothing), scores, forecasted)
