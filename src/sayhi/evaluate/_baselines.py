"""Decision rules that need no learning, to put the learned pipeline in context.

- **Furhat's engagement rule**: Furhat's default treats a user within about
  1 m as engaged; here the user-to-robot distance comes from the distance
  proxy (body and face size in the image) and the robot speaks once it falls
  below the threshold, waits before. It never listens.
- **Wait, then speak**: a clock, no perception: wait for a fixed time after the
  interaction starts (by default the median time to the first non-``wait``
  label in the training data), then speak.
- **Shortcuts** (:class:`ShortcutBaseline` argmax per frame, or
  :class:`ShortcutScorer`'s class probabilities for a commit rule): models
  that can only read how near the visitor is, for how long and, for the
  *mouth cue* shortcut, how much the jaw moved over the last 3 s (a logistic
  regression on three numbers: the cue sayhi's simulator gives openers).
"""

from __future__ import annotations

import numpy as np

from sayhi.errors import ConfigError
from sayhi.schema import BLENDSHAPE_SLICE, BLENDSHAPES, FPS, LABELS, DistanceOptions, distance_m

__all__ = ["ShortcutBaseline", "ShortcutScorer", "SHORTCUTS", "furhat_rule", "wait_then_speak",
           "median_wait_s", "mouth_cue_columns"]  # fmt: skip

_JAW = BLENDSHAPE_SLICE.start + BLENDSHAPES.index("jawOpen")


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


def mouth_cue_columns(features: np.ndarray, window_s: float = 3.0) -> np.ndarray:
    """Causal columns (N, 3): distance proxy, seconds since first within 2.5 m (-1 before),
    and the mean absolute frame-to-frame change of jawOpen over the last ``window_s``."""
    cols = _shortcut_columns(features, True)[:, :2]
    jaw = np.asarray(features[:, _JAW], dtype=float)
    change = np.abs(np.diff(jaw, prepend=jaw[:1]))
    c = np.concatenate([[0.0], np.cumsum(change)])
    i = np.arange(1, len(jaw) + 1)
    lo = np.maximum(0, i - int(round(window_s * FPS)))
    return np.column_stack([cols, (c[i] - c[lo]) / (i - lo)])


#: Shortcut kinds of :class:`ShortcutScorer`: columns, and a tree (True) or a logistic regression.
SHORTCUTS = {
    "shortcut: distance": (lambda f: _shortcut_columns(f, False), True),
    "shortcut: distance + time": (lambda f: _shortcut_columns(f, True), True),
    "shortcut: mouth cue": (mouth_cue_columns, False),
}


class ShortcutScorer:
    """Class probabilities (N, 3, ``LABELS`` order) of a shortcut of :data:`SHORTCUTS`.

    ``fit(interactions)`` returns itself; ``scores(features)`` as the window
    classifier's, so a commit rule can be tuned on it the same way.
    """

    def __init__(self, kind: str, max_depth: int = 5):
        if kind not in SHORTCUTS:
            raise ValueError(f"unknown shortcut {kind!r}; known: {', '.join(SHORTCUTS)}")
        self.kind, self.max_depth = kind, max_depth

    def _estimator(self):
        if SHORTCUTS[self.kind][1]:
            from sklearn.tree import DecisionTreeClassifier

            return DecisionTreeClassifier(max_depth=self.max_depth, class_weight="balanced",
                                          random_state=0)  # fmt: skip
        from sklearn.linear_model import LogisticRegression
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import StandardScaler

        return make_pipeline(StandardScaler(), LogisticRegression(class_weight="balanced",
                                                                  max_iter=1000))  # fmt: skip

    def fit(self, interactions) -> ShortcutScorer:
        columns = SHORTCUTS[self.kind][0]
        X = np.concatenate([columns(i.features) for i in interactions])
        y = np.concatenate([i.labels for i in interactions])
        missing = sorted(set(LABELS) - set(y))
        if missing:
            raise ConfigError(f"{self.kind}: the training interactions have no frame labelled "
                              f"{missing}")  # fmt: skip
        self.model_ = self._estimator().fit(X, y)
        return self

    def scores(self, features: np.ndarray) -> np.ndarray:
        return self.model_.predict_proba(SHORTCUTS[self.kind][0](features))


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
