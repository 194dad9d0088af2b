"""Decision rules that need no learning, to put the learned pipeline in context.

- **Furhat's engagement rule**: Furhat's default treats a user within about
  1 m as engaged; here the user-to-robot distance comes from the distance
  proxy (body and face size in the image) and the robot speaks once it falls
  below the threshold, waits before. It never listens.
- **Wait, then speak**: a clock, no perception: wait for a fixed time after the
  interaction starts (by default the median time to the first non-``wait``
  label in the training data), then speak.
"""

from __future__ import annotations

import numpy as np

from sayhi.schema import FPS, DistanceOptions, distance_m

__all__ = ["ShortcutBaseline", "furhat_rule", "wait_then_speak", "median_wait_s"]


def furhat_rule(
    features: np.ndarray, threshold_m: float = 1.0, opts: DistanceOptions = DistanceOptions()
) -> np.ndarray:
    """Actions (str, N) of Furhat's rule: ``speak`` within ``threshold_m``, else ``wait``."""
    d = distance_m(features, opts)
    return np.where(d <= threshold_m, "speak", "wait").astype(object)


def wait_then_speak(n_frames: int, wait_s: float) -> np.ndarray:
    """Actions (str, N): ``wait`` for ``wait_s`` seconds, then ``speak``."""
    k = int(round(wait_s * FPS))
    return np.array(["wait"] * min(k, n_frames) + ["speak"] * max(0, n_frames - k), dtype=object)


def median_wait_s(label_arrays) -> float:
    """Median seconds until the first non-wait label (over interactions)."""
    firsts = []
    for labels in label_arrays:
        idx = np.flatnonzero(np.asarray(labels, dtype=object) != "wait")
        firsts.append((idx[0] if len(idx) else len(labels)) / FPS)
    return float(np.median(firsts))


def _shortcut_columns(features: np.ndarray, with_time: bool, close_m: float = 2.5) -> np.ndarray:
    """Causal columns: distance proxy; with_time adds seconds since first within close_m."""
    d = distance_m(features, DistanceOptions())
    if not with_time:
        return d[:, None]
    near = d <= close_m
    first = int(np.argmax(near)) if near.any() else len(d)
    since = np.where(np.arange(len(d)) >= first, (np.arange(len(d)) - first) / FPS, -1.0)
    return np.column_stack([d, since, np.minimum.accumulate(d)])


class ShortcutBaseline:
    """A depth-5 tree on the distance proxy alone, or with the time since the visitor came close.

    A model that does not beat these has not learned body language: they can
    only tell how near the visitor is and for how long.

    Parameters
    ----------
    with_time : bool
        Add seconds since the distance proxy first fell to 2.5 m, and the
        nearest distance so far (both causal).
    """

    def __init__(self, with_time: bool = False, max_depth: int = 5):
        self.with_time = with_time
        self.max_depth = max_depth

    @property
    def name(self) -> str:
        return "shortcut: distance + time" if self.with_time else "shortcut: distance"

    def fit(self, interactions) -> ShortcutBaseline:
        from sklearn.tree import DecisionTreeClassifier

        X = np.concatenate([_shortcut_columns(i.features, self.with_time) for i in interactions])
        y = np.concatenate([i.labels for i in interactions])
        self.tree_ = DecisionTreeClassifier(max_depth=self.max_depth, class_weight="balanced",
                                            random_state=0).fit(X, y)  # fmt: skip
        return self

    def actions(self, features: np.ndarray) -> np.ndarray:
        """Actions (str, N) for one interaction's rows (argmax per frame)."""
        return self.tree_.predict(_shortcut_columns(features, self.with_time)).astype(object)
