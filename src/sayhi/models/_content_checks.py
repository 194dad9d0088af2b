"""Checks of what trusted types hold, for the types native code indexes unchecked.

skops can check that a file holds only trusted types, not that their
contents are sound. scikit-learn's tree traversal, the histogram gradient
boosting predictor and libsvm read node, feature and support-vector indices
straight from the arrays a file provides: an index out of range there is a
read outside memory (a crash, or worse), a child index pointing backwards an
endless loop. Each check returns ``None`` for a sound object or one line
saying what is wrong; :mod:`sayhi.models._skops` runs them on every loaded
object of their type before a model is returned.
"""

from __future__ import annotations

import numpy as np

from sayhi.models._trusted import register_content_check

__all__ = ["check_forest_tree", "check_hgb", "check_selector", "check_svc", "check_tree"]


def _tree_problem(left, right, is_leaf, feature, n_features: int) -> str | None:
    """Shared by both tree layouts: children after their parent and in range, features in range."""
    left, right = np.asarray(left, dtype=np.int64), np.asarray(right, dtype=np.int64)
    n = len(left)
    if n == 0:
        return "a tree has no nodes"
    inner = ~np.asarray(is_leaf, dtype=bool)
    idx = np.arange(n)
    for child in (left, right):
        c, p = child[inner], idx[inner]
        if ((c <= p) | (c >= n)).any():
            return "a tree node's child index is out of range or points backwards"
    f = np.asarray(feature, dtype=np.int64)[inner]
    if ((f < 0) | (f >= n_features)).any():
        return f"a tree node splits on a feature outside 0..{n_features - 1}"
    return None


def check_tree(tree) -> str | None:
    """``sklearn.tree._tree.Tree``: node links, leaves and features consistent."""
    left, right = tree.children_left, tree.children_right
    leaf = left == -1
    if ((right == -1) != leaf).any():
        return "a tree node has exactly one child"
    if tree.value.shape[0] != tree.node_count or len(left) != tree.node_count:
        return "a tree's arrays disagree on its number of nodes"
    return _tree_problem(left, right, leaf, tree.feature, int(tree.n_features))


def check_forest_tree(estimator) -> str | None:
    """A fitted decision tree reads as many features as its estimator takes."""
    tree = getattr(estimator, "tree_", None)
    if tree is not None and int(tree.n_features) != int(estimator.n_features_in_):
        return "a decision tree's node arrays and its estimator disagree on the number of features"
    return None


def check_hgb(model) -> str | None:
    """``HistGradientBoostingClassifier``: every predictor's nodes consistent, numeric splits."""
    from sklearn.ensemble._hist_gradient_boosting.common import PREDICTOR_RECORD_DTYPE

    n_features = int(model.n_features_in_)
    for per_class in model._predictors:
        for predictor in per_class:
            nodes = predictor.nodes
            if not isinstance(nodes, np.ndarray) or nodes.dtype != PREDICTOR_RECORD_DTYPE:
                return "a gradient-boosting predictor's nodes are not scikit-learn's node records"
            if nodes["is_categorical"].any():
                return "a gradient-boosting predictor has categorical splits (sayhi's features are numeric)"
            problem = _tree_problem(nodes["left"], nodes["right"], nodes["is_leaf"],
                                    nodes["feature_idx"], n_features)  # fmt: skip
            if problem:
                return problem
    return None


def check_svc(svc) -> str | None:
    """``SVC``: the arrays libsvm reads agree on the numbers of classes, vectors and features."""
    sv = np.asarray(svc.support_vectors_)
    n_class = len(svc.classes_)
    n_pairs = n_class * (n_class - 1) // 2
    n_support = np.asarray(svc._n_support)
    expected = {
        "support_vectors_": (sv, (sv.shape[0], int(svc.n_features_in_))),
        "_n_support": (n_support, (n_class,)),
        "_dual_coef_": (np.asarray(svc._dual_coef_), (n_class - 1, sv.shape[0])),
        "_intercept_": (np.asarray(svc._intercept_), (n_pairs,)),
        "support_": (np.asarray(svc.support_), (sv.shape[0],)),
    }
    for name, (array, shape) in expected.items():
        if array.shape != shape:
            return f"the SVC's {name} has shape {array.shape}, expected {shape}"
    if (n_support < 0).any() or int(n_support.sum()) != sv.shape[0]:
        return "the SVC's support-vector counts do not add up to its support vectors"
    for name in ("_probA", "_probB"):
        if np.asarray(getattr(svc, name)).size not in (0, n_pairs):
            return f"the SVC's {name} does not fit its number of classes"
    if svc.kernel not in ("rbf", "linear", "poly", "sigmoid") or svc._sparse:
        return (
            f"the SVC uses kernel {svc.kernel!r} / sparse support vectors, which sayhi never saves"
        )
    return None


def check_selector(selector) -> str | None:
    """sayhi's ``FeatureSelector``: its selection is exactly what its group spec gives."""
    from sayhi.schema import N_FEATURES, FeatureSelection, parse_groups

    selection = getattr(selector, "selection_", None)
    if selection is None:
        return None  # unfitted: transform refuses it
    if not isinstance(selection, FeatureSelection) or selector.n_features_in_ != N_FEATURES:
        return "the feature selector is not one sayhi fitted"
    try:
        same = selection == parse_groups(selector.groups, selection.distance)
    except Exception:  # noqa: BLE001  any failure means the fields are not sayhi's
        same = False
    if not same:
        return f"the feature selector's columns are not those of its groups {selector.groups!r}"
    return None


for _name, _check in {
    "sklearn.tree._tree.Tree": check_tree,
    "sklearn.tree._classes.DecisionTreeClassifier": check_forest_tree,
    "sklearn.ensemble._hist_gradient_boosting.gradient_boosting.HistGradientBoostingClassifier":
        check_hgb,
    "sklearn.svm._classes.SVC": check_svc,
    "sayhi.models.action.FeatureSelector": check_selector,
}.items():  # fmt: skip
    register_content_check(_name, _check)
