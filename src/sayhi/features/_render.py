"""Overlay landmarks, labels and predictions on video frames, so a person can check them.

:func:`draw_overlay` is pure (it draws on an array); :func:`render_video` reads
the video and writes the result through :mod:`sayhi.features.video`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from sayhi.errors import DatasetError, VideoError
from sayhi.features.video import VideoReader, VideoWriter
from sayhi.schema import (
    DETECTION_COLUMNS,
    FACE_SLICE,
    FEATURE_COLUMNS,
    FPS,
    LAYOUT,
    LEFT_HAND_SLICE,
    POSE_SLICE,
    RIGHT_HAND_SLICE,
)

__all__ = ["draw_overlay", "render_video", "RenderResult", "POSE_CONNECTIONS", "HAND_CONNECTIONS"]

#: MediaPipe's pose skeleton (pairs of landmark indices).
POSE_CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 7), (0, 4), (4, 5), (5, 6), (6, 8), (9, 10),
    (11, 12), (11, 13), (13, 15), (15, 17), (15, 19), (15, 21), (17, 19),
    (12, 14), (14, 16), (16, 18), (16, 20), (16, 22), (18, 20), (11, 23),
    (12, 24), (23, 24), (23, 25), (24, 26), (25, 27), (26, 28), (27, 29),
    (28, 30), (29, 31), (30, 32), (27, 31), (28, 32),
)  # fmt: skip
#: MediaPipe's hand skeleton.
HAND_CONNECTIONS = (
    (0, 1), (1, 2), (2, 3), (3, 4), (0, 5), (5, 6), (6, 7), (7, 8), (5, 9),
    (9, 10), (10, 11), (11, 12), (9, 13), (13, 14), (14, 15), (15, 16),
    (13, 17), (0, 17), (17, 18), (18, 19), (19, 20),
)  # fmt: skip

_COLOURS = {  # RGB
    "pose": (0, 255, 0),
    "face": (255, 255, 255),
    "left_hand": (255, 128, 0),
    "right_hand": (0, 160, 255),
    "listen": (0, 200, 255),
    "speak": (255, 80, 80),
    "wait": (200, 200, 200),
}


def _px(xy: np.ndarray, w: int, h: int) -> np.ndarray:
    return np.round(xy * np.array([w, h])).astype(np.int32)


def draw_overlay(
    rgb: np.ndarray,
    row: np.ndarray,
    detected: np.ndarray,
    *,
    label: str | None = None,
    prediction: str | None = None,
) -> np.ndarray:
    """Draw one frame's landmarks (and label/prediction) on a copy of ``rgb``.

    Parameters
    ----------
    rgb : ndarray (H, W, 3) uint8
    row : ndarray (N_FEATURES,), a schema row
    detected : ndarray (len(PARTS),) bool, in ``PARTS`` order
    label, prediction : str, optional

    Returns
    -------
    ndarray (H, W, 3) uint8
    """
    import cv2

    out = np.ascontiguousarray(rgb.copy())
    h, w = out.shape[:2]
    r = max(1, round(min(w, h) / 240))
    if detected[0]:
        pose = row[POSE_SLICE].reshape(33, 4)
        seen = np.any(pose[:, :2] != 0, axis=1)  # zeroed by the visibility rule
        pts = _px(pose[:, :2], w, h)
        for a, b in POSE_CONNECTIONS:
            if seen[a] and seen[b]:
                cv2.line(out, tuple(map(int, pts[a])), tuple(map(int, pts[b])), _COLOURS["pose"], r)
        for p in pts[seen]:
            cv2.circle(out, tuple(map(int, p)), r + 1, _COLOURS["pose"], -1)
    if detected[1]:
        for p in _px(row[FACE_SLICE].reshape(468, 3)[:, :2], w, h):
            cv2.circle(out, tuple(map(int, p)), max(1, r // 2), _COLOURS["face"], -1)
    for j, (sl, name) in enumerate(
        ((LEFT_HAND_SLICE, "left_hand"), (RIGHT_HAND_SLICE, "right_hand"))
    ):
        if detected[2 + j]:
            pts = _px(row[sl].reshape(21, 3)[:, :2], w, h)
            for a, b in HAND_CONNECTIONS:
                cv2.line(out, tuple(map(int, pts[a])), tuple(map(int, pts[b])), _COLOURS[name], r)
    scale = max(0.35, min(w, h) / 600)
    y = int(24 * scale) + 4
    for title, value in (("label", label), ("predicted", prediction)):
        if value:
            colour = _COLOURS.get(value, (255, 255, 0))
            cv2.putText(out, f"{title}: {value}", (6, y), cv2.FONT_HERSHEY_SIMPLEX, scale,
                        colour, max(1, r), cv2.LINE_AA)  # fmt: skip
            y += int(28 * scale) + 4
    return out


@dataclass(frozen=True)
class RenderResult:
    """What :func:`render_video` wrote."""

    path: Path
    n_frames: int
    n_overlaid: int


def render_video(
    video: Path,
    table: pd.DataFrame,
    out: Path,
    *,
    offset_s: float = 0.0,
    predictions: np.ndarray | None = None,
) -> RenderResult:
    """Draw a table's landmarks onto its video and write an .mp4.

    Each video frame gets the table row nearest in time (within half a 10 fps
    frame); frames outside the table's time range are copied unchanged.

    Parameters
    ----------
    video : Path
    table : DataFrame
        A per-interaction table (``sayhi.data`` schema); a ``prediction``
        column, when present, is drawn too.
    out : Path
    offset_s : float
        Source time of the table's frame 0 (for trimmed interactions).
    predictions : ndarray (N,) of str, optional
        One per table row; wins over a ``prediction`` column.

    Raises
    ------
    DatasetError
        If the table lacks the schema's columns or predictions do not fit it.
    VideoError
        If the video cannot be read or the output written.
    """
    base = dict.fromkeys(f"{p.flag}_detected" for p in LAYOUT if not p.optional)
    missing = [c for c in ("timestamp_s", *base) if c not in table.columns]
    if missing or not all(c in table.columns for c in FEATURE_COLUMNS[:4]):
        raise DatasetError(f"the table to render lacks schema columns {missing or 'features'}")
    # a table of an older schema lacks the optional parts: absent (0.0, flag False)
    rows = table.reindex(columns=list(FEATURE_COLUMNS), fill_value=0.0).to_numpy(np.float32)
    detected = table.reindex(columns=list(DETECTION_COLUMNS), fill_value=False).to_numpy(bool)
    times = table["timestamp_s"].to_numpy(float) + offset_s
    labels = (
        table["label"].astype(object).where(table["label"].notna(), None).to_numpy()
        if "label" in table
        else None
    )
    if predictions is None and "prediction" in table.columns:
        predictions = table["prediction"].astype(object).to_numpy()
    if predictions is not None and len(predictions) != len(table):
        raise DatasetError(f"{len(predictions)} predictions for a table of {len(table)} rows")
    n = n_over = 0
    with VideoReader(video) as reader:
        fps = reader.info.fps if reader.info.fps > 0 else 30.0
        with VideoWriter(out, fps, (reader.info.width, reader.info.height)) as writer:
            for _, t, rgb in reader:
                k = int(np.searchsorted(times, t))
                cands = [c for c in (k - 1, k) if 0 <= c < len(times)]
                best = min(cands, key=lambda c: abs(times[c] - t)) if cands else None
                if best is not None and abs(times[best] - t) <= 0.5 / FPS + 1e-6:
                    rgb = draw_overlay(
                        rgb, rows[best], detected[best],
                        label=None if labels is None else labels[best],
                        prediction=None if predictions is None else predictions[best],
                    )  # fmt: skip
                    n_over += 1
                writer.write(rgb)
                n += 1
    if n == 0:
        raise VideoError(f"video '{video}' gave no frames to render")
    return RenderResult(Path(out), n, n_over)
