"""The one allow-list of what a sayhi model file may contain, by exact full name.

A skops file (an action classifier, a policy's estimator) is a tree of nodes;
each node names the *loader* skops rebuilds it with (``ObjectNode``: an
object from its attributes, ``NdArrayNode``: a numpy array, ...) and a type by
full name. sayhi loads a file only if every node's loader is listed below and
its type is listed for that loader, name for name: never by prefix, never by
what the file itself says it needs. Loaders that call a named function or
method (``FunctionNode``, ``MethodNode``, ``PartialNode``,
``OperatorFuncNode``, ``ConstructorFromReduceNode``) are not listed at all.

The list is what sayhi's own pipelines contain: ``sayhi train``'s SVC and
random forest behind a feature-group selector, and the scikit-learn
estimators a policy model kind may use (histogram gradient boosting, PCA,
scaling, logistic regression, pipelines and column transformers).
``tests/models/test_model_safety.py`` trains every kind and checks that each
saved file needs nothing else, and that every name here is a class.

Another model kind adds its own types with :func:`register_trusted_types`
(and a check of their contents with :func:`register_content_check`) in the
module that defines the kind.

Types whose contents native code indexes without bounds checks (decision
trees, gradient-boosting predictors, libsvm's support vectors) are trusted
only together with a content check (``sayhi.models._content_checks``), run
after the file is rebuilt and before the model is returned.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

__all__ = [
    "BIT_GENERATORS",
    "content_checks",
    "register_content_check",
    "register_trusted_types",
    "trusted_types",
]

_BUILTIN_SCALARS = ("builtins.bool", "builtins.float", "builtins.int", "builtins.str")
_NUMPY_SCALARS = tuple(
    f"numpy.{name}"
    for name in ("bool", "float16", "float32", "float64", "int8", "int16", "int32", "int64",
                 "uint8", "uint16", "uint32", "uint64", "str_")
)  # fmt: skip

#: Estimators and the objects inside them (by the module that defines them).
_OBJECTS = (
    # sayhi's own feature-group selector
    "sayhi.models.action.FeatureSelector",
    "sayhi.schema._groups.FeatureSelection",
    "sayhi.schema._distance.DistanceOptions",
    # `sayhi train --action svc / rf`
    "sklearn.pipeline.Pipeline",
    "sklearn.svm._classes.SVC",
    "sklearn.ensemble._forest.RandomForestClassifier",
    "sklearn.tree._classes.DecisionTreeClassifier",
    # for policy model kinds
    "sklearn.compose._column_transformer.ColumnTransformer",
    "sklearn.decomposition._pca.PCA",
    "sklearn.preprocessing._data.StandardScaler",
    "sklearn.preprocessing._label.LabelEncoder",
    "sklearn.linear_model._logistic.LogisticRegression",
    "sklearn.ensemble._hist_gradient_boosting.gradient_boosting.HistGradientBoostingClassifier",
    "sklearn.ensemble._hist_gradient_boosting.binning._BinMapper",
    "sklearn.ensemble._hist_gradient_boosting.predictor.TreePredictor",
    "sklearn._loss.loss.HalfBinomialLoss",
    "sklearn._loss.loss.HalfMultinomialLoss",
    "sklearn._loss.link.Interval",
    "sklearn._loss.link.LogitLink",
    "sklearn._loss.link.MultinomialLogit",
)

_TRUSTED: dict[str, set[str]] = {
    "DictNode": {"builtins.dict"},
    "ListNode": {"builtins.list"},
    "TupleNode": {"builtins.tuple"},
    "SliceNode": {"builtins.slice"},
    # skops writes every JSON value as "builtins.str" and rebuilds it with json.loads
    "JsonNode": {"builtins.str"},
    # types as values (a dict's key types, a dtype parameter)
    "TypeNode": {*_BUILTIN_SCALARS, *_NUMPY_SCALARS},
    "NdArrayNode": {"numpy.ndarray", *_NUMPY_SCALARS},
    "DTypeNode": {"numpy.dtype"},
    "ObjectNode": set(_OBJECTS),
    "TreeNode": {"sklearn.tree._tree.Tree"},
    "LossNode": {
        "sklearn._loss._loss.CyHalfBinomialLoss",
        "sklearn._loss._loss.CyHalfMultinomialLoss",
    },  # fmt: skip
    "RandomStateNode": {"numpy.random.mtrand.RandomState"},
    "RandomGeneratorNode": {"numpy.random._generator.Generator"},
}

#: The bit generators a ``numpy.random.Generator`` in a file may name (skops
#: reads the name from the file's data and calls it).
BIT_GENERATORS = frozenset(
    f"numpy.random.{name}" for name in ("MT19937", "PCG64", "PCG64DXSM", "Philox", "SFC64")
)

_CHECKS: dict[str, Callable[[object], str | None]] = {}


def trusted_types() -> dict[str, frozenset[str]]:
    """The allow-list: skops loader name -> the full type names accepted for it.

    ``CachedNode`` (a second reference to an object already in the file) is
    accepted for any name listed for another loader.
    """
    return {loader: frozenset(names) for loader, names in _TRUSTED.items()}


def register_trusted_types(loader: str, names: Iterable[str]) -> None:
    """Accept the types ``names`` (full names) for skops ``loader`` in model files.

    Parameters
    ----------
    loader : str
        The skops node loader, usually ``"ObjectNode"`` (an estimator rebuilt
        from its attributes). Loaders that call a function named by the file
        cannot be registered.
    names : iterable of str
        Full type names, as ``type(obj).__module__ + "." + type(obj).__qualname__``.

    Raises
    ------
    ValueError
        If ``loader`` is one that runs a named callable, or a name is not a
        dotted full name.
    """
    if loader in _NOT_REGISTRABLE:
        raise ValueError(f"skops loader {loader!r} calls what the file names; it is never trusted")
    names = list(names)
    bad = [n for n in names if not isinstance(n, str) or "." not in n or n.endswith(".")]
    if bad:
        raise ValueError(f"not full type names: {bad}")
    _TRUSTED.setdefault(loader, set()).update(names)


def register_content_check(type_name: str, check: Callable[[object], str | None]) -> None:
    """Check every loaded object of ``type_name`` with ``check`` before a model is returned.

    ``check(obj)`` returns ``None`` if the object is sound, else one line
    saying what is wrong (the loader adds the file's name).
    """
    _CHECKS[type_name] = check


def content_checks() -> dict[str, Callable[[object], str | None]]:
    """Registered content checks by full type name."""
    return dict(_CHECKS)


# Loaders that call a function or method the file names, and CachedNode
# (accepted for what the other loaders accept).
_NOT_REGISTRABLE = frozenset({
    "FunctionNode", "MethodNode", "PartialNode", "OperatorFuncNode",
    "ConstructorFromReduceNode", "DefaultDictNode", "CachedNode",
})  # fmt: skip
