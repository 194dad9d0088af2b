"""Causal window and context features of a frame stream (pure, streaming).

Per frame a short *base* row is computed from the full feature row (1,714):
a PCA projection of the row, the mouth and eye blendshapes, the mouth gap
and head turn measured on the face mesh, the detection flags and the
distance proxy. :class:`ContextState` turns the stream of base rows into one
feature vector per frame from the past only: the base row, its mean and
change over the last frames, the spread of the mouth signals, and the
context of the visit so far (seconds since the visitor first came within
``close_m``, the nearest distance so far, the share of recent frames with a
face). With ``long_window`` on (30 frames = 3 s by default) ten more: the
maximum and the mean absolute frame-to-frame change of jawOpen, mouthClose,
mouthFunnel and the mesh mouth gap over the long window, the mean absolute
change of jawOpen since the visitor came close, and the share of the long
window's frames with a face looking at the camera (|head turn| < 0.15). A
change counts only between two consecutive frames that both have a face:
a face appearing or vanishing is not mouth movement. Training computes the features with the very same state machine as
the live loop, frame by frame, so what the classifier saw in training is
what it sees live.
"""

from __future__ import annotations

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
    DistanceOptions,
    distance_m,
)

__all__ = ["LOOKING_TURN", "MOUTH_BLENDSHAPES", "ContextOptions", "ContextState", "base_rows",
           "context_features"]  # fmt: skip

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
#: Offsets after the PCA part of the long window's mouth signals: jawOpen,
#: mouthClose, mouthFunnel, mesh mouth gap; and of head turn and the face flag.
_LONG = (0, 1, 2, len(MOUTH_BLENDSHAPES))
_TURN, _FACE = len(MOUTH_BLENDSHAPES) + 1, len(MOUTH_BLENDSHAPES) + 2
#: |head turn| below which a face looks at the camera.
LOOKING_TURN = 0.15
_N_LONG = 2 * len(_LONG) + 2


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
    long_window : int
        Frames of the long-window mouth and gaze features (0: none; model
        folders written before they existed load with 0).
    """

    window: int = 10
    delta: int = 5
    close_m: float = 2.5
    recent: int = 20
    long_window: int = 30


def _face_points(*points: tuple[int, int]) -> np.ndarray:
    """Columns of a full row holding mesh point ``i``'s coordinate ``c`` (0 x, 1 y)."""
    return np.array([FACE_SLICE.start + 3 * i + c for i, c in points])


#: y of forehead, chin, lower and upper lip; x of the cheeks and the nose tip.
_GEOMETRY = _face_points((10, 1), (152, 1), (14, 1), (13, 1), (454, 0), (234, 0), (1, 0))


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``num / den`` where ``den > 0``, else 0."""
    ok = den > 0
    return np.where(ok, num / np.where(ok, den, 1), 0.0)


def _face_geometry(x: np.ndarray) -> np.ndarray:
    """Mouth gap over face height and head turn (nose off the cheeks' midpoint), (N, 2)."""
    top, chin, lower, upper, right, left, nose = x[:, _GEOMETRY].T
    gap = _ratio(np.abs(lower - upper), np.abs(top - chin))
    turn = _ratio(nose - (right + left) / 2, np.abs(right - left))
    return np.stack([gap, turn], axis=1)


def _project(x: np.ndarray, mean: np.ndarray, components: np.ndarray) -> np.ndarray:
    """PCA projection (N, K) in float64, one matrix-vector product per row.

    BLAS sums a matrix product of many rows in another order than that of
    one row, and a tree threshold can fall between the two results: row by
    row, a row alone and the same row in a batch project to the same bits.
    """
    c = components.astype(np.float64, copy=False)
    xc = x.astype(np.float64) - mean
    return np.array([c @ r for r in xc]).reshape(len(x), len(c))


def base_rows(x: np.ndarray, mean: np.ndarray, components: np.ndarray,
              distance: DistanceOptions = DistanceOptions()) -> np.ndarray:  # fmt: skip
    """Base rows (N, K + 16 + 6) of feature rows (N, N_FEATURES); PCA ``components`` (K, N_FEATURES).

    ``components`` may be given as float64 already (saves converting them per call).
    """
    x = np.asarray(x, dtype=np.float32).reshape(-1, N_FEATURES)
    face = (x[:, FACE_SLICE] != 0).any(axis=1)
    pose = (x[:, POSE_SLICE] != 0).any(axis=1)
    hands = (x[:, LEFT_HAND_SLICE.start : RIGHT_HAND_SLICE.stop] != 0).any(axis=1)  # L then R
    extra = np.column_stack([_face_geometry(x), face, pose, hands, distance_m(x, distance)])
    return np.hstack([_project(x, mean, components), x[:, _BS], extra]).astype(np.float64)


class _Recent:
    """The last ``n`` rows of a stream in time order, in one preallocated array."""

    def __init__(self, n: int, width: int):
        self._buf = np.zeros((n, width))
        self._len = 0

    def push(self, row) -> None:
        if self._len < len(self._buf):
            self._buf[self._len] = row
            self._len += 1
        else:
            self._buf[:-1] = self._buf[1:]
            self._buf[-1] = row

    @property
    def rows(self) -> np.ndarray:
        """(n or fewer, width), oldest first (a view)."""
        return self._buf[: self._len]


class _LongWindow:
    """The long-window mouth and gaze features of a stream of base rows (see the module doc)."""

    def __init__(self, k: int, frames: int):
        self._signals = np.array([k + i for i in _LONG])
        self._turn, self._face = k + _TURN, k + _FACE
        # per frame: the signals, their change from the previous frame (0 unless
        # both frames have a face), whether both have one, whether it looks
        self._recent = _Recent(frames, 2 * len(_LONG) + 2)
        self._prev: tuple[np.ndarray, bool] | None = None
        self._jaw = [0.0, 0]  # sum of |change| of jawOpen since close, pairs counted

    def update(self, base: np.ndarray, close: bool) -> np.ndarray:
        """This frame's features (10,); ``close``: the previous frame was already close."""
        sig, face = base[self._signals], bool(base[self._face] > 0)
        pair = self._prev is not None and face and self._prev[1]
        change = np.abs(sig - self._prev[0]) if pair else np.zeros(len(_LONG))
        if pair and close:
            self._jaw = [self._jaw[0] + change[0], self._jaw[1] + 1]
        self._prev = (sig, face)
        looking = face and abs(base[self._turn]) < LOOKING_TURN
        self._recent.push(np.concatenate([sig, change, [pair, looking]]))
        w, m = self._recent.rows, len(_LONG)
        pairs = w[1:]  # the first frame's change is to a frame before the window
        n_pairs = pairs[:, 2 * m].sum()
        move = pairs[:, m : 2 * m].sum(axis=0) / n_pairs if n_pairs else np.zeros(m)
        jaw = self._jaw[0] / self._jaw[1] if self._jaw[1] else 0.0
        return np.concatenate([w[:, :m].max(axis=0), move, [jaw, w[:, -1].mean()]])


class ContextState:
    """The streaming state that turns base rows into feature vectors (past frames only)."""

    def __init__(self, n_components: int, options: ContextOptions = ContextOptions()):
        self.k = int(n_components)
        self.options = options
        self._spread = np.array([self.k + i for i in _SPREAD])
        self.reset()

    def reset(self) -> None:
        o = self.options
        self._rows = _Recent(max(o.window, o.delta + 1), self._width)
        self._faces = _Recent(o.recent, 1)
        self._long = _LongWindow(self.k, o.long_window) if o.long_window > 0 else None
        self._frame = 0
        self._close_at: int | None = None
        self._nearest = np.inf

    @property
    def _width(self) -> int:
        return self.k + len(MOUTH_BLENDSHAPES) + _N_EXTRA

    @property
    def n_features(self) -> int:
        long = _N_LONG if self.options.long_window > 0 else 0
        return 3 * self._width + len(_SPREAD) + 4 + long

    def update(self, base: np.ndarray) -> np.ndarray:
        """Feed one base row; return this frame's feature vector (n_features,)."""
        o = self.options
        self._rows.push(base)
        d = base[-1]
        self._faces.push(base[-4])
        was_close = self._close_at is not None
        if self._close_at is None and d <= o.close_m:
            self._close_at = self._frame
        self._nearest = min(self._nearest, d)
        rows = self._rows.rows
        recent = rows[-o.window :]
        back = rows[-o.delta - 1] if len(rows) > o.delta else rows[0]
        spread = recent[:, self._spread].std(axis=0)
        since_close = -1.0 if self._close_at is None else (self._frame - self._close_at) / FPS
        faces = float(self._faces.rows.mean())
        context = [since_close, self._nearest, self._frame / FPS, faces]
        parts = [base, recent.mean(axis=0), base - back, spread, context]
        if self._long is not None:
            parts.append(self._long.update(base, was_close))
        self._frame += 1
        return np.concatenate(parts)


def context_features(x: np.ndarray, mean: np.ndarray, components: np.ndarray,
                     options: ContextOptions = ContextOptions()) -> np.ndarray:  # fmt: skip
    """Feature vectors (N, F) of one interaction's rows (N, N_FEATURES), as the live loop sees them."""
    base = base_rows(x, mean, components)
    state = ContextState(len(components), options)
    return np.stack([state.update(b) for b in base])
