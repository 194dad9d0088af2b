"""One labelled interaction in memory: pure data, no I/O."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa

from sayhi.schema import DETECTION_COLUMNS, FEATURE_COLUMNS, FPS, LABELS, LAYOUT, PARTS, SLICES

__all__ = ["Interaction", "arrow_rows", "detected_from_features"]


def detected_from_features(features: np.ndarray) -> np.ndarray:
    """Detection flags (N, len(PARTS)) per flag of ``PARTS``: any of its columns non-zero.

    Used where a producer did not record detections; a detector that did (the
    MediaPipe extractor, the simulator) passes its own flags.
    """
    idx = {c: i for i, c in enumerate(FEATURE_COLUMNS)}
    return np.stack(
        [np.any(features[:, [idx[c] for c in cols]] != 0, axis=1) for cols in PARTS.values()],
        axis=1,
    )


def arrow_rows(start: int, features, labels, timestamps, detected, parts=LAYOUT) -> pa.Table:
    """Rows ``start, start+1, ...`` of an interaction table, as on disk.

    The meta columns, then the columns of ``parts`` (a dataset's parts: one
    of an older schema is written without the newer parts' columns and
    flags), built column by column from the full rows
    (1,700+ columns: much faster than through pandas). ``timestamps`` None:
    ``frame / FPS``. A whole table is ``start=0``; a streamed one is written
    in such pieces.
    """
    n = len(features)
    frames = np.arange(start, start + n, dtype=np.int64)
    ts = frames / FPS if timestamps is None else np.asarray(timestamps, dtype=np.float64)
    cols = {
        "frame": pa.array(frames),
        "timestamp_s": pa.array(ts),
        "label": pa.array([None if v is None or v is pd.NA else str(v) for v in labels],
                          type=pa.string()),
    }  # fmt: skip
    flags = {p.flag for p in parts}
    for j, (flag, c) in enumerate(zip(PARTS, DETECTION_COLUMNS, strict=True)):
        if flag in flags:
            cols[c] = pa.array(np.asarray(detected[:, j], dtype=bool))
    feats = np.ascontiguousarray(np.asarray(features, dtype=np.float32).T)  # -> (C, N)
    for p in parts:
        for j, c in zip(range(SLICES[p.name].start, SLICES[p.name].stop), p.columns, strict=True):
            cols[c] = pa.array(feats[j])
    return pa.table(cols)


@dataclass(frozen=True)
class Interaction:
    """A labelled interaction: its manifest row and its per-frame arrays.

    Attributes
    ----------
    interaction_id : str
    features : ndarray of shape (N, N_FEATURES), float32
    labels : ndarray of shape (N,), object: str (one of ``LABELS``), or None
        where a frame has no label (an extracted video not annotated yet)
    timestamps : ndarray of shape (N,), seconds from the first frame
    meta : dict
        The manifest row (split, gender, opener, source, utterance_s, ...).
    detected : ndarray of shape (N, len(PARTS)), bool, per flag of ``PARTS``; when not
        given, derived from the features (a part with any non-zero column)
    """

    interaction_id: str
    features: np.ndarray
    labels: np.ndarray
    timestamps: np.ndarray
    meta: dict
    detected: np.ndarray | None = None

    def __post_init__(self):
        if self.detected is None:
            object.__setattr__(self, "detected", detected_from_features(np.asarray(self.features)))

    def __len__(self) -> int:
        return len(self.features)

    @property
    def label_ids(self) -> np.ndarray:
        """Labels as indices into ``LABELS``."""
        lookup = {name: i for i, name in enumerate(LABELS)}
        return np.array([lookup[s] for s in self.labels], dtype=np.int64)

    @property
    def utterance_frame(self) -> int | None:
        """Frame index of the first utterance, or None when unknown."""
        t = self.meta.get("utterance_s")
        if t is None or (isinstance(t, float) and np.isnan(t)):
            return None
        return int(np.clip(round(float(t) * FPS), 0, len(self) - 1))

    @property
    def opener(self) -> str:
        """Who opened: the manifest's ``opener``, else what the labels imply.

        By the annotation rules a ``listen`` frame means the user opens and a
        ``speak`` frame that the robot does; "unknown" when neither is there.
        """
        opener = self.meta.get("opener")
        if opener in ("user", "robot"):
            return opener
        labels = set(self.labels)
        if "listen" in labels and "speak" not in labels:
            return "user"
        if "speak" in labels and "listen" not in labels:
            return "robot"
        return "unknown"

    def to_arrow(self) -> pa.Table:
        """The on-disk table of this interaction: META_COLUMNS then FEATURE_COLUMNS."""
        return arrow_rows(0, self.features, self.labels, self.timestamps, self.detected)

    def to_table(self) -> pd.DataFrame:
        """The on-disk table of this interaction, as a DataFrame."""
        return self.to_arrow().to_pandas()
