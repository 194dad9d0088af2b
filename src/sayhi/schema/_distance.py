"""A user-to-robot distance proxy from landmark sizes in the image.

The paper names explicit user-to-robot distance as the next feature to try.
A camera gives no depth, but the size of a body part in the image falls as 1/d
with distance d: for a pinhole camera with horizontal field of view ``hfov``,
a part of true width ``W`` metres that spans ``w`` in normalised image x units
stands at

    d = W / (2 * w * tan(hfov / 2)).

Three parts are measured: shoulder width, face width (mesh points 234 and
454, the cheek extremes) and torso height (shoulder midpoint to hip midpoint,
in y units, with the vertical field of view from the aspect ratio). The
proxy is their median over the parts that are present, clipped to
``[min_m, max_m]``; a frame where nothing is present gets ``max_m`` ("far").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sayhi.schema._layout import FACE_SLICE, POSE_SLICE

__all__ = [
    "DistanceOptions", "DISTANCE_COLUMNS", "distance_features", "distance_m", "focal_lengths",
]  # fmt: skip

DISTANCE_COLUMNS: tuple[str, ...] = (
    "dist_shoulder_m",
    "dist_face_m",
    "dist_torso_m",
    "dist_m",
)

_L_SHOULDER, _R_SHOULDER, _L_HIP, _R_HIP = 11, 12, 23, 24
_FACE_LEFT, _FACE_RIGHT = 234, 454
#: Columns of a full row holding the x, y of the parts measured.
_XY = np.array([POSE_SLICE.start + 4 * i + c for i in (_L_SHOULDER, _R_SHOULDER, _L_HIP, _R_HIP)
                for c in (0, 1)] + [FACE_SLICE.start + 3 * i + c for i in (_FACE_LEFT, _FACE_RIGHT)
                                    for c in (0, 1)])  # fmt: skip


def focal_lengths(hfov_deg: float, aspect: float) -> tuple[float, float]:
    """Pinhole focal lengths (fx, fy) in normalised image units (square pixels).

    A point at lateral offset X and depth Z lands at ``x = 0.5 + fx * X / Z``.
    """
    fx = 0.5 / math.tan(math.radians(hfov_deg) / 2.0)
    return fx, fx * aspect


@dataclass(frozen=True)
class DistanceOptions:
    """Camera and body parameters of the distance proxy.

    Parameters
    ----------
    hfov_deg : float
        Horizontal field of view of the camera, degrees.
    aspect : float
        Image width / height (for the vertical field of view).
    shoulder_width_m, face_width_m, torso_height_m : float
        Typical adult sizes; a person larger than typical appears nearer.
    min_m, max_m : float
        Clip range; ``max_m`` also stands for "nobody visible".
    """

    hfov_deg: float = 70.0
    aspect: float = 4.0 / 3.0
    shoulder_width_m: float = 0.40
    face_width_m: float = 0.15
    torso_height_m: float = 0.50
    min_m: float = 0.2
    max_m: float = 8.0

    @property
    def fx(self) -> float:
        """Focal length in normalised x units."""
        return focal_lengths(self.hfov_deg, self.aspect)[0]

    @property
    def fy(self) -> float:
        """Focal length in normalised y units (square pixels)."""
        return focal_lengths(self.hfov_deg, self.aspect)[1]


def _part_sizes(rows: np.ndarray) -> np.ndarray:
    """Shoulder width, face width and torso height (N, 3) in image units; 0 where absent."""
    p = rows[:, _XY]  # -> (N, 12): x, y of shoulders L R, hips L R, cheeks L R
    # zero coordinates mean "below visibility threshold or not detected"
    seen = (p[:, :8] != 0).reshape(-1, 4, 2).any(axis=2)  # -> (N, 4)
    shoulder = np.where(seen[:, 0] & seen[:, 1], _norm(p[:, 0:2] - p[:, 2:4]), 0.0)
    face_w = _norm(p[:, 8:10] - p[:, 10:12])
    mid_sh = (p[:, 1] + p[:, 3]) / 2
    mid_hip = (p[:, 5] + p[:, 7]) / 2
    torso = np.where(seen.all(axis=1), np.abs(mid_hip - mid_sh), 0.0)
    return np.stack([shoulder, face_w, torso], axis=1)


def _norm(xy: np.ndarray) -> np.ndarray:
    """Euclidean length of (N, 2) vectors (as ``np.linalg.norm(xy, axis=1)``)."""
    return np.sqrt(xy[:, 0] * xy[:, 0] + xy[:, 1] * xy[:, 1])


def _part_distances(rows: np.ndarray, opts: DistanceOptions) -> np.ndarray:
    """Distance (N, 3) from each part's size, clipped; NaN where the part is absent."""
    size = _part_sizes(np.asarray(rows, dtype=np.float32))
    true = np.array([opts.fx * opts.shoulder_width_m, opts.fx * opts.face_width_m,
                     opts.fy * opts.torso_height_m], dtype=np.float32)  # fmt: skip
    ok = size > 1e-4
    d = np.where(ok, true / np.where(ok, size, 1), np.nan)
    return np.minimum(np.maximum(d, opts.min_m), opts.max_m)


def _median(parts: np.ndarray, opts: DistanceOptions) -> np.ndarray:
    """The median (N,) over the present parts of (N, 3) distances; ``max_m`` if none is."""
    s = np.sort(parts, axis=1)  # NaN sort last
    n = 3 - np.isnan(parts).sum(axis=1)
    pair = (s[:, 0] + s[:, 1]) / np.float32(2)
    med = np.where(n == 3, s[:, 1], np.where(n == 2, pair, s[:, 0]))
    return np.where(n == 0, np.float32(opts.max_m), med)


def distance_features(rows: np.ndarray, opts: DistanceOptions = DistanceOptions()) -> np.ndarray:
    """Distance proxies for full feature rows.

    Parameters
    ----------
    rows : ndarray of shape (N, N_FEATURES)

    Returns
    -------
    ndarray of shape (N, 4), float32
        shoulder-, face-, torso-based distance and their median, metres.
    """
    parts = _part_distances(rows, opts)
    out = np.concatenate([np.where(np.isnan(parts), opts.max_m, parts),
                          _median(parts, opts)[:, None]], axis=1)  # fmt: skip
    return out.astype(np.float32)


def distance_m(rows: np.ndarray, opts: DistanceOptions = DistanceOptions()) -> np.ndarray:
    """The combined distance proxy (metres) of each row, shape (N,), float32."""
    return _median(_part_distances(rows, opts), opts)
