"""A fitted gradient-boosted tree ensemble as plain arrays (safetensors, no code on load).

scikit-learn's ``HistGradientBoostingClassifier`` is fast to train; its
trees are exported here to padded arrays (trees T, nodes M) and evaluated
with numpy, all trees at once, one depth level per step: the same class
probabilities as ``predict_proba`` (tests check it), a fraction of its
per-call overhead on one row, and a storage format that is only numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sayhi.errors import ModelError

__all__ = ["TreeEnsemble"]

_NODE = np.dtype([("threshold", "f8"), ("value", "f8"), ("left", "i4"), ("right", "i4"),
                  ("feature", "i4"), ("missing_right", "i4")])  # fmt: skip


@dataclass(frozen=True)
class TreeEnsemble:
    """Boosted trees for ``n_classes`` classes; tree ``t`` belongs to class ``t % n_classes``.

    Arrays (T trees, M nodes at most): ``feature`` (T, M) int32, ``threshold``
    (T, M) float64 (go left when ``x <= threshold``), ``left``/``right``
    (T, M) int32, ``leaf`` (T, M) bool, ``value`` (T, M) float64,
    ``missing_left`` (T, M) bool (NaN goes left), ``baseline`` (n_classes,).
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    leaf: np.ndarray
    value: np.ndarray
    missing_left: np.ndarray
    baseline: np.ndarray
    depth: int

    @classmethod
    def from_sklearn(cls, model) -> TreeEnsemble:
        """Export a fitted multi-class ``HistGradientBoostingClassifier``."""
        trees = [p.nodes for it in model._predictors for p in it]
        if len(model.classes_) < 3 or any(t["is_categorical"].any() for t in trees):
            raise ModelError("only multi-class, numerical-feature boosted trees are exported")
        m = max(len(t) for t in trees)

        def pad(field, dtype):
            out = np.zeros((len(trees), m), dtype=dtype)
            for i, t in enumerate(trees):
                out[i, : len(t)] = t[field]
            return out

        return cls(
            feature=pad("feature_idx", np.int32), threshold=pad("num_threshold", np.float64),
            left=pad("left", np.int32), right=pad("right", np.int32),
            leaf=pad("is_leaf", bool), value=pad("value", np.float64),
            missing_left=pad("missing_go_to_left", bool),
            baseline=np.asarray(model._baseline_prediction, dtype=np.float64).reshape(-1),
            depth=int(max(t["depth"].max() for t in trees)),
        )  # fmt: skip

    @property
    def n_classes(self) -> int:
        return len(self.baseline)

    @cached_property
    def _nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """All trees' nodes as one record array (node ``t * M + i``) and the roots, for :meth:`raw`.

        A record holds what a step needs (32 bytes: one cache line serves a
        visit); ``left`` and ``right`` are flat indices, and a leaf is its
        own child, so a walk of ``depth`` steps ends on every tree's leaf with
        no test for leaves.
        """
        t, m = self.feature.shape
        base = (np.arange(t) * m)[:, None]
        me = base + np.arange(m)
        nodes = np.empty(t * m, dtype=_NODE)
        nodes["threshold"], nodes["value"] = self.threshold.ravel(), self.value.ravel()
        nodes["left"] = np.where(self.leaf, me, base + self.left).ravel()
        nodes["right"] = np.where(self.leaf, me, base + self.right).ravel()
        nodes["feature"], nodes["missing_right"] = self.feature.ravel(), ~self.missing_left.ravel()
        return nodes, base.ravel()

    def raw(self, X: np.ndarray) -> np.ndarray:
        """Raw scores (N, n_classes) of rows X (N, F)."""
        X = np.asarray(X, dtype=np.float64)
        nodes, roots = self._nodes
        n, f = X.shape
        offset = (np.arange(n) * f)[:, None]
        node = roots + np.zeros_like(offset)  # -> (N, T)
        flat_x = X.ravel()
        has_nan = bool(np.isnan(flat_x).any())
        for _ in range(self.depth):
            at = nodes.take(node)
            x = flat_x.take(at["feature"] + offset)
            go_right = x > at["threshold"]  # x <= threshold goes left
            if has_nan:
                go_right = np.where(np.isnan(x), at["missing_right"].astype(bool), go_right)
            node = np.where(go_right, at["right"], at["left"])
        per_class = nodes.take(node)["value"].reshape(n, -1, self.n_classes).sum(axis=1)
        return per_class + self.baseline

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Class probabilities (N, n_classes): the softmax of :meth:`raw`."""
        r = self.raw(X)
        e = np.exp(r - r.max(axis=1, keepdims=True))
        return e / e.sum(axis=1, keepdims=True)

    def arrays(self) -> dict[str, np.ndarray]:
        """The ensemble as named arrays (for safetensors)."""
        return {
            k: np.ascontiguousarray(getattr(self, k))
            for k in ("feature", "threshold", "left", "right", "value", "baseline")
        } | {"leaf": self.leaf.astype(np.uint8), "missing_left": self.missing_left.astype(np.uint8)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], depth: int) -> TreeEnsemble:
        """Rebuild from :meth:`arrays`; checks shapes and node indices."""
        try:
            out = cls(feature=arrays["feature"].astype(np.int32),
                      threshold=arrays["threshold"].astype(np.float64),
                      left=arrays["left"].astype(np.int32), right=arrays["right"].astype(np.int32),
                      leaf=arrays["leaf"].astype(bool), value=arrays["value"].astype(np.float64),
                      missing_left=arrays["missing_left"].astype(bool),
                      baseline=arrays["baseline"].astype(np.float64), depth=int(depth))  # fmt: skip
        except KeyError as exc:
            raise ModelError(f"tree arrays lack {exc}") from exc
        shape = out.feature.shape
        m = shape[1]
        if any(
            a.shape != shape
            for a in (out.threshold, out.left, out.right, out.leaf, out.value, out.missing_left)
        ) or shape[0] % len(out.baseline):
            raise ModelError(f"tree arrays of inconsistent shapes (trees x nodes {shape})")
        if out.left.min() < 0 or out.left.max() >= m or out.right.min() < 0 or out.right.max() >= m:
            raise ModelError("tree arrays point to nodes that do not exist")
        return out
