"""Rules every feature row obeys, whatever produced it (video or simulator)."""

from __future__ import annotations

import numpy as np

from sayhi.schema._layout import POSE_LANDMARKS, POSE_SLICE, VISIBILITY_THRESHOLD

__all__ = ["apply_visibility_rule"]


def apply_visibility_rule(rows: np.ndarray, threshold: float = VISIBILITY_THRESHOLD) -> np.ndarray:
    """Zero the coordinates of body landmarks whose visibility is below ``threshold``.

    The paper's rule: "landmarks with visibility values below this threshold
    being assigned zero coordinates". Visibility itself is kept. Works in
    place on a float array of shape (N, N_FEATURES) or (N_FEATURES,) and returns it.
    """
    flat = rows.reshape(-1, rows.shape[-1])
    pose = flat[:, POSE_SLICE].reshape(len(flat), len(POSE_LANDMARKS), 4)  # view -> (N, 33, xyzv)
    low = pose[:, :, 3] < threshold
    pose[low, :3] = 0.0
    flat[:, POSE_SLICE] = pose.reshape(len(flat), -1)
    return rows
