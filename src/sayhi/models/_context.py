"""Causal window and context features of a frame stream (pure, streaming).

Per frame a short *base* row is computed from the full feature row (1,714):
a PCA projection of the row, the mouth and eye blendshapes, the mouth gap
and head turn measured on the face mesh, the detection flags and the
distance proxy. :class:`ContextState` turns the stream of base rows into one
feature vector per frame from the past only: the base row, its mean and
change over the last frames, the spread of the mouth signals, and the
context of the visit so far (seconds since the visitor first came within
``close_m``, the nearest distance so far, the share of recent frames with a
face). Training computes the features with the very same state machine as
the live loop, frame by frame, so what the classifier saw in training is
what it sees live.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from sayhi.schema import (
    BLENDSHAPE_SLICE,
    BLENDSHAPES,
    FACE_SLICE,
    FPS,
    LEFT_HAND_SLICE,
    N_FEATURES,
    POSE_SLICE,
    RIGHT_HAND_SLICE,
)
from sayhi.schema._distance import DistanceOptions, distance_m

__all__ = ["MOUTH_BLENDSHAPES", "ContextOptions", "ContextState", "base_rows", "context_features"]

MOUTH_BLENDSHAPES = (
    "jawOpen", "mouthClose", "mouthFunnel", "mouthPucker", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight", "mouthSmileLeft",
    "mouthSmileRight", "mouthStretchLeft", "mouthStretchRight", "eyeLookOutLeft",
    "eyeLookInLeft", "eyeBlinkLeft", "browInnerUp",
)  # fmt: skip
_BS = np.array([BLENDSHAPES.index(n) for n in MOUTH_BLENDSHAPES]) + BLENDSHAPE_SLICE.start
_N_EXTRA = 6  # mouth gap, head turn, face, pose, hands detected, distance
#: Columns of the base row whose spread over the window is a feature.
_SPREAD = (0, 1, 2)  # offsets after the PCA part: jawOpen, mouthClose, mouthFunnel


@dataclass(frozen=True)
class ContextOptions:
    """Window and context settings.

    Parameters
    ----------
    window : int
        Frames of the running mean and spread (10 = 1 s).
    delta : int
        Frames back for the change feature.
    close_m : float
        Distance (proxy, metres) from which a visitor counts as close.
    recent : int
        Frames of the "face seen recently" share.
    """

    window: int = 10
    delta: int = 5
    close_m: float = 2.5
    recent: int = 20


def _face_geometry(x: np.ndarray) -> np.ndarray:
    """Mouth gap over face height and head turn (nose off the cheeks' midpoint), (N, 2)."""
    face = x[:, FACE_SLICE].reshape(len(x), -1, 3)
    height = np.abs(face[:, 10, 1] - face[:, 152, 1])
    width = np.abs(face[:, 454, 0] - face[:, 234, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        gap = np.where(height > 0, np.abs(face[:, 14, 1] - face[:, 13, 1]) / height, 0.0)
        turn = np.where(width > 0, (face[:, 1, 0] - (face[:, 454, 0] + face[:, 234, 0]) / 2)
                        / width, 0.0)  # fmt: skip
    return np.stack([gap, turn], axis=1)


def base_rows(x: np.ndarray, mean: np.ndarray, components: np.ndarray,
              distance: DistanceOptions = DistanceOptions()) -> np.ndarray:  # fmt: skip
    """Base rows (N, K + 16 + 6) of feature rows (N, 1714); PCA ``components`` (K, 1714)."""
    x = np.asarray(x, dtype=np.float32).reshape(-1, N_FEATURES)
    # a row alone and the same row in a batch must project to the same bits (a
    # tree threshold can fall between the two; a batched matrix product sums in
    # another order): one matrix-vector product per row, in float64
    comps = components.astype(np.float64)
    centered = x.astype(np.float64) - mean
    pca = np.array([comps @ row for row in centered]).reshape(len(x), len(comps))  # -> (N, K)
    face = (x[:, FACE_SLICE] != 0).any(axis=1)
    pose = (x[:, POSE_SLICE] != 0).any(axis=1)
    hands = (x[:, LEFT_HAND_SLICE] != 0).any(axis=1) | (x[:, RIGHT_HAND_SLICE] != 0).any(axis=1)
    extra = np.column_stack([_face_geometry(x), face, pose, hands, distance_m(x, distance)])
    return np.hstack([pca, x[:, _BS], extra]).astype(np.float64)


class ContextState:
    """The streaming state that turns base rows into feature vectors (past frames only)."""

    def __init__(self, n_components: int, options: ContextOptions = ContextOptions()):
        self.k = int(n_components)
        self.options = options
        self.reset()

    def reset(self) -> None:
        o = self.options
        self._rows: deque = deque(maxlen=max(o.window, o.delta + 1))
        self._faces: deque = deque(maxlen=o.recent)
        self._frame = 0
        self._close_at: int | None = None
        self._nearest = np.inf

    @property
    def n_features(self) -> int:
        b = self.k + len(MOUTH_BLENDSHAPES) + _N_EXTRA
        return 3 * b + len(_SPREAD) + 4

    def update(self, base: np.ndarray) -> np.ndarray:
        """Feed one base row; return this frame's feature vector (n_features,)."""
        o = self.options
        self._rows.append(base)
        d = base[-1]
        self._faces.append(base[-4])
        if self._close_at is None and d <= o.close_m:
            self._close_at = self._frame
        self._nearest = min(self._nearest, d)
        rows = np.asarray(self._rows)
        recent = rows[-o.window :]
        back = rows[-o.delta - 1] if len(rows) > o.delta else rows[0]
        spread = recent[:, [self.k + i for i in _SPREAD]].std(axis=0)
        since_close = -1.0 if self._close_at is None else (self._frame - self._close_at) / FPS
        context = [since_close, self._nearest, self._frame / FPS, float(np.mean(self._faces))]
        self._frame += 1
        return np.concatenate([base, recent.mean(axis=0), base - back, spread, context])


def context_features(x: np.ndarray, mean: np.ndarray, components: np.ndarray,
                     options: ContextOptions = ContextOptions()) -> np.ndarray:  # fmt: skip
    """Feature vectors (N, F) of one interaction's rows (N, 1714), as the live loop sees them."""
    base = base_rows(x, mean, components)
    state = ContextState(len(components), options)
    return np.stack([state.update(b) for b in base])
