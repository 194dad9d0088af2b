"""The action classifier: one frame of features -> wait / speak / listen.

The paper compares a support vector classifier and a random forest, both
tuned with ``GridSearchCV`` (10 folds), and keeps the SVC (75.3 % on all
features). Here each is a scikit-learn ``Pipeline`` of a feature-group
selector and the estimator, so ``GridSearchCV``, ``clone`` and skops all
apply; folds are grouped by interaction, because frames of one interaction
are strongly correlated and a frame-level split leaks.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from pathlib import Path

import joblib
import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.ensemble import RandomForestClassifier
from sklearn.model_selection import GridSearchCV, GroupKFold
from sklearn.pipeline import Pipeline
from sklearn.svm import SVC

from sayhi.errors import ConfigError, ModelError, NotFittedError
from sayhi.models._fast_svc import CompiledSVC
from sayhi.models._options import SearchOptions
from sayhi.schema import LABELS, N_FEATURES, parse_groups

__all__ = [
    "FeatureSelector",
    "PAPER_PARAMS",
    "PAPER_GRIDS",
    "SearchOptions",
    "SearchResult",
    "make_action_classifier",
    "search_action_classifier",
    "ActionScorer",
    "class_scores",
    "save_action_classifier",
    "load_action_classifier",
]

#: The paper's best hyper-parameters (Table II).
PAPER_PARAMS = {
    "svc": {"C": 1.0, "gamma": "scale", "kernel": "rbf", "class_weight": "balanced"},
    "rf": {"n_estimators": 100, "max_features": "sqrt", "bootstrap": True,
           "class_weight": "balanced"},
}  # fmt: skip

#: Grids for the paper preset; the paper lists only the winners, so these are
#: the usual neighbourhoods of them (each contains the paper's best point).
PAPER_GRIDS = {
    "svc": {"C": [0.1, 1.0, 10.0], "gamma": ["scale", "auto"], "kernel": ["rbf"],
            "class_weight": ["balanced", None]},
    "rf": {"n_estimators": [50, 100, 200], "max_features": ["sqrt", "log2"],
           "bootstrap": [True, False], "class_weight": ["balanced", None]},
}  # fmt: skip


class FeatureSelector(TransformerMixin, BaseEstimator):
    """Select a feature group (``"all"``, ``"face"``, ``"face+blendshapes"``, ...).

    Input rows are full schema rows (N, N_FEATURES); output is the group's columns.
    """

    def __init__(self, groups: str = "all"):
        self.groups = groups

    def fit(self, X, y=None):
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != N_FEATURES:
            raise ConfigError(f"action classifier input must be (N, {N_FEATURES}), got {X.shape}")
        self.selection_ = parse_groups(self.groups)
        self.n_features_in_ = N_FEATURES
        return self

    def transform(self, X):
        if not hasattr(self, "selection_"):
            raise NotFittedError("FeatureSelector is not fitted; call fit first")
        return self.selection_.transform(X)

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "selection_")


def make_action_classifier(
    kind: str = "svc", groups: str = "all", random_state: int = 0, **params
) -> Pipeline:
    """A pipeline ``select -> clf`` with the paper's hyper-parameters.

    Parameters
    ----------
    kind : {"svc", "rf"}
    groups : str
        Feature group spec (see :func:`sayhi.schema.parse_groups`).
    **params
        Override the paper's hyper-parameters of the estimator.
    """
    if kind not in PAPER_PARAMS:
        raise ConfigError(f"unknown action classifier {kind!r}; use 'svc' or 'rf'")
    parse_groups(groups)  # fail early on a bad spec
    merged = {**PAPER_PARAMS[kind], **params}
    if kind == "svc":
        clf = SVC(random_state=random_state, **merged)
    else:
        # n_jobs=1 by default: parallel overhead makes one live row cost ~20 ms
        clf = RandomForestClassifier(**{"random_state": random_state, "n_jobs": 1, **merged})
    return Pipeline([("select", FeatureSelector(groups)), ("clf", clf)])


class ActionScorer:
    """Per-class scores of a fitted action classifier, built once for fast reuse.

    A random forest gives its class probabilities. An SVC trained as in the
    paper (no Platt scaling, which costs five extra fits) gives a softmax of
    its one-vs-rest decision values: a monotone confidence whose argmax is the
    SVC's prediction, not a calibrated probability. The SVC's kernel runs as a
    float32 matrix product (:class:`~sayhi.models._fast_svc.CompiledSVC`).
    """

    def __init__(self, model: Pipeline):
        clf = model[-1]
        if not hasattr(clf, "classes_"):
            raise NotFittedError("the action classifier is not fitted; call fit first")
        if tuple(clf.classes_) != LABELS:
            raise ModelError(f"classifier classes {list(clf.classes_)} are not {list(LABELS)}")
        self.model = model
        self.select = model[:-1]
        # Our own two-step pipelines: call the selection directly (the
        # Pipeline's transform machinery costs more than the selection).
        first = model[0]
        self._selection = first.selection_ if len(model) == 2 and isinstance(
            first, FeatureSelector) else None  # fmt: skip
        self.compiled = CompiledSVC(clf) if isinstance(clf, SVC) and clf.kernel == "rbf" else None
        self.kind = "svc" if isinstance(clf, SVC) else "rf"

    def __call__(self, rows: np.ndarray) -> np.ndarray:
        """Scores (N, 3) in ``LABELS`` order for full feature rows (N, N_FEATURES)."""
        X = self._selection.transform(rows) if self._selection else self.select.transform(rows)
        if self.compiled is None and self.kind == "rf":
            return self.model[-1].predict_proba(X)
        d = self.compiled.decision_ovr(X) if self.compiled else self.model[-1].decision_function(X)
        e = np.exp(d - d.max(axis=1, keepdims=True))
        return e / e.sum(axis=1, keepdims=True)


def class_scores(model: Pipeline, X: np.ndarray) -> np.ndarray:
    """Per-class scores (N, 3) in ``LABELS`` order (see :class:`ActionScorer`)."""
    return ActionScorer(model)(X)


@dataclass
class SearchResult:
    model: Pipeline
    best_params: dict
    cv_scores: dict = field(default_factory=dict)


def search_action_classifier(
    kind: str,
    groups: str,
    X: np.ndarray,
    y: np.ndarray,
    interaction_ids: np.ndarray,
    options: SearchOptions = SearchOptions(),
    params: dict | None = None,
) -> SearchResult:
    """Fit an action classifier, with a grouped grid search when a grid is given.

    Folds are ``GroupKFold`` over interaction ids: no interaction has frames
    in both the training and the validation part of a fold. ``params``
    override the paper's hyper-parameters of the estimator.
    """
    params = params or {}
    base = make_action_classifier(kind, groups, **params)
    if not options.grid:
        with _backend(options):
            model = base.fit(X, y)
        shown = {k: v for k, v in params.items() if k != "n_jobs"}  # not a hyper-parameter
        return SearchResult(model, {**PAPER_PARAMS[kind], **shown})
    n_groups = len(np.unique(interaction_ids))
    if options.folds > n_groups:
        raise ConfigError(
            f"{options.folds} folds need at least as many interactions, got {n_groups}"
        )
    grid = {f"clf__{k}": v for k, v in options.grid.items()}
    search = GridSearchCV(
        base, grid, cv=GroupKFold(n_splits=options.folds), scoring="accuracy",
        n_jobs=options.n_jobs, refit=True, verbose=options.verbose,
    )  # fmt: skip
    with _backend(options):
        search.fit(X, y, groups=interaction_ids)
    cv = {
        "params": [
            {k.removeprefix("clf__"): v for k, v in p.items()} for p in search.cv_results_["params"]
        ],
        "mean_accuracy": search.cv_results_["mean_test_score"].tolist(),
        "std_accuracy": search.cv_results_["std_test_score"].tolist(),
        "best_accuracy": float(search.best_score_),
        "folds": options.folds,
    }
    best = {k.removeprefix("clf__"): v for k, v in search.best_params_.items()}
    return SearchResult(search.best_estimator_, best, cv)


@contextlib.contextmanager
def _backend(options: SearchOptions):
    with joblib.parallel_backend(options.backend, n_jobs=options.n_jobs):
        yield


def save_action_classifier(model: Pipeline, path: str | Path) -> None:
    """Write a fitted pipeline as skops (loads without running arbitrary code)."""
    import skops.io as sio

    sio.dump(model, path)


def load_action_classifier(path: str | Path, data: bytes | None = None) -> Pipeline:
    """Load a pipeline written by :func:`save_action_classifier`.

    The file is audited before anything in it is built: only the types on
    sayhi's allow-list (:func:`sayhi.models.trusted_types`) are accepted, and
    trees and support vectors are checked for consistency
    (:func:`sayhi.models._skops.load_skops`).

    Parameters
    ----------
    path : path
        The ``.skops`` file.
    data : bytes, optional
        Its bytes, when already read (and verified against a manifest).

    Raises
    ------
    ModelError
        If the file is missing, not a skops file, holds anything not on the
        list, or is not a scikit-learn pipeline.
    """
    from sayhi.models._skops import load_skops

    model = load_skops(path, data)
    if not isinstance(model, Pipeline):
        raise ModelError(
            f"'{path}' holds a {type(model).__name__}, not an action classifier pipeline"
        )
    return model
