"""The window classifier: causal window and context features -> boosted trees.

The classifier behind sayhi's own timing policy (``sayhi.timing``'s
:class:`~sayhi.timing.WindowPolicy`): a PCA of the feature rows (fitted on
the training frames), the causal window and context features of
:mod:`sayhi.models._context`, and a ``HistGradientBoostingClassifier``
exported to plain arrays (:class:`~sayhi.models._trees.TreeEnsemble`). It
scores one frame in well under a millisecond and is stored as safetensors
plus JSON: nothing in its folder can run code when loaded.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError, ModelError
from sayhi.models._context import ContextOptions, ContextState, base_rows, context_features
from sayhi.models._store import model_parts
from sayhi.models._trees import TreeEnsemble
from sayhi.schema import BASE_PARTS, LABELS, parts_with_values

__all__ = ["WindowOptions", "WindowClassifier", "fit_window_classifier",
           "save_window_arrays", "load_window_arrays"]  # fmt: skip

ARRAYS = "window.safetensors"


@dataclass(frozen=True)
class WindowOptions:
    """How to train the window classifier.

    Parameters
    ----------
    n_components : int
        PCA components of the feature rows.
    context : ContextOptions
    max_iter, learning_rate, max_depth, max_leaf_nodes, l2
        Gradient boosting (scikit-learn's ``HistGradientBoostingClassifier``).
    pca_frames : int
        At most this many training frames fit the PCA.
    frame_step : int
        The trees learn from every ``frame_step``-th frame (features are
        computed on every frame; neighbouring frames are near copies).
    threads : int
        Threads of the tree fit (more than the free cores slows it down
        many times over on a shared machine).
    seed : int
    """

    n_components: int = 24
    context: ContextOptions = field(default_factory=ContextOptions)
    max_iter: int = option(160, "sayhi's window policy: boosting iterations.")
    learning_rate: float = 0.1
    max_depth: int = 6
    max_leaf_nodes: int = 31
    l2: float = 1.0
    pca_frames: int = 8000
    frame_step: int = 2
    threads: int = 1
    seed: int = 0
    #: Histogram bins per feature of the boosting (fewer: a faster fit, for quick runs).
    max_bins: int = 255

    def check(self) -> None:
        """Raise ConfigError for settings that cannot train."""
        for name in (
            "n_components",
            "max_iter",
            "max_depth",
            "pca_frames",
            "frame_step",
            "threads",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"window classifier: {name} must be at least 1, "
                                  f"got {getattr(self, name)}")  # fmt: skip
        if not 2 <= self.max_bins <= 255:
            raise ConfigError(
                f"window classifier: max_bins must be in [2, 255], got {self.max_bins}"
            )
        if self.max_leaf_nodes < 2:
            raise ConfigError(f"window classifier: max_leaf_nodes must be at least 2, "
                              f"got {self.max_leaf_nodes}")  # fmt: skip
        if not 0 < self.learning_rate <= 1:
            raise ConfigError(f"window classifier: learning_rate must be in (0, 1], "
                              f"got {self.learning_rate}")  # fmt: skip
        c = self.context
        if c.window < 1 or c.delta < 1 or c.recent < 1 or c.close_m <= 0 or c.long_window < 0:
            raise ConfigError(f"window classifier: context window, delta and recent must be at "
                              f"least 1 frame, long_window 0 or more and close_m positive, "
                              f"got {c}")  # fmt: skip


@dataclass
class WindowClassifier:
    """PCA + context features + tree ensemble; scores in ``LABELS`` order."""

    mean: np.ndarray  # (N_FEATURES,) float32
    components: np.ndarray  # (K, N_FEATURES) float32
    trees: TreeEnsemble
    options: WindowOptions
    parts: tuple[str, ...] = BASE_PARTS  # the feature parts of its training rows
    _components64: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        # converted once: base rows project in float64 (see sayhi.models._context)
        self._components64 = self.components.astype(np.float64)

    def state(self) -> ContextState:
        """A fresh streaming feature state for one visitor."""
        return ContextState(len(self.components), self.options.context)

    def base(self, row: np.ndarray) -> np.ndarray:
        return base_rows(row, self.mean, self._components64)[0]

    def features(self, x: np.ndarray) -> np.ndarray:
        """Feature vectors (N, F) of one whole interaction (as the stream computes them)."""
        return context_features(x, self.mean, self._components64, self.options.context)

    def scores(self, x: np.ndarray) -> np.ndarray:
        """Class probabilities (N, 3) of one whole interaction's rows (N, N_FEATURES)."""
        return self.trees.predict_proba(self.features(x))


def _pca(x: np.ndarray, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    from sklearn.utils.extmath import randomized_svd

    mean = x.mean(axis=0)
    _, _, vt = randomized_svd(x - mean, k, random_state=seed)  # -> (k, C)
    return mean.astype(np.float32), vt.astype(np.float32)


def fit_window_classifier(interactions: Sequence, options: WindowOptions = WindowOptions()
                          ) -> WindowClassifier:  # fmt: skip
    """Fit on the frames of ``interactions`` (each with features and labels).

    Raises
    ------
    ConfigError
        If the options cannot train, or a label of ``LABELS`` has no frame.
    """
    from threadpoolctl import threadpool_limits

    options.check()
    with threadpool_limits(options.threads):
        return _fit(interactions, options)


def _fit(interactions: Sequence, options: WindowOptions) -> WindowClassifier:
    y = np.concatenate([i.labels for i in interactions])
    missing = [lab for lab in LABELS if lab not in set(y)]
    if missing:
        raise ConfigError(f"the training interactions have no frame labelled {missing}")
    rng = np.random.default_rng(options.seed)
    x_all = np.concatenate([i.features for i in interactions])
    pick = rng.choice(len(x_all), min(len(x_all), options.pca_frames), replace=False)
    mean, comps = _pca(x_all[np.sort(pick)].astype(np.float64), options.n_components, options.seed)
    parts = parts_with_values(x_all)
    del x_all
    step = slice(None, None, options.frame_step)
    feats = np.concatenate([context_features(i.features, mean, comps, options.context)[step]
                            for i in interactions])  # fmt: skip
    y = np.concatenate([i.labels[step] for i in interactions])
    gb = _boosting(options).fit(feats, y)
    if tuple(gb.classes_) != LABELS:
        raise ModelError(f"classes {tuple(gb.classes_)} differ from {LABELS}")
    return WindowClassifier(mean, comps, TreeEnsemble.from_sklearn(gb), options, parts)


def _boosting(options: WindowOptions):
    from sklearn.ensemble import HistGradientBoostingClassifier

    return HistGradientBoostingClassifier(
        max_iter=options.max_iter, learning_rate=options.learning_rate,
        max_depth=options.max_depth, max_leaf_nodes=options.max_leaf_nodes,
        l2_regularization=options.l2, class_weight="balanced", early_stopping=False,
        max_bins=options.max_bins,
        random_state=options.seed,
    )  # fmt: skip


def options_to_json(options: WindowOptions) -> dict:
    return asdict(options)


def options_from_json(raw: dict) -> WindowOptions:
    try:
        # folders written before the long-window features have none
        ctx = ContextOptions(**{"long_window": 0, **raw.get("context", {})})
        return WindowOptions(**{**raw, "context": ctx})
    except TypeError as exc:
        raise ModelError(f"window classifier options are not valid ({exc})") from exc


def save_window_arrays(model: WindowClassifier, folder: str | os.PathLike) -> dict:
    """Write the arrays to ``folder/window.safetensors``; returns the manifest fields."""
    from safetensors.numpy import save_file

    arrays = {"pca_mean": model.mean, "pca_components": model.components}
    arrays |= {f"trees.{k}": v for k, v in model.trees.arrays().items()}
    save_file({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(Path(folder, ARRAYS)))
    return {"window": options_to_json(model.options), "tree_depth": model.trees.depth,
            "n_trees": int(len(model.trees.feature)), "parts": list(model.parts)}  # fmt: skip


def load_window_arrays(folder: str | os.PathLike, manifest: dict) -> WindowClassifier:
    """Read what :func:`save_window_arrays` wrote.

    Raises
    ------
    ModelError
        If the arrays are missing, unreadable or inconsistent with the manifest.
    """
    from safetensors import SafetensorError
    from safetensors.numpy import load_file

    path = Path(folder, ARRAYS)
    try:
        arrays = load_file(str(path))
    except (FileNotFoundError, SafetensorError, OSError) as exc:
        raise ModelError(f"'{path}' could not be read ({exc})") from exc
    try:
        options = options_from_json(manifest["window"])
        trees = TreeEnsemble.from_arrays(
            {k[len("trees."):]: v for k, v in arrays.items() if k.startswith("trees.")},
            manifest["tree_depth"])  # fmt: skip
        mean, comps = arrays["pca_mean"], arrays["pca_components"]
    except KeyError as exc:
        raise ModelError(f"'{path}' or its manifest lacks {exc}") from exc
    model = WindowClassifier(mean, comps, trees, options, model_parts(manifest))
    if comps.shape != (options.n_components, len(mean)):
        raise ModelError(f"'{path}': PCA components {comps.shape} do not match the manifest")
    if trees.feature.max() >= model.state().n_features:
        raise ModelError(f"'{path}': trees use features the window features do not have")
    return model
