"""Models: pose forecaster, action classifier, and their storage on disk."""

from sayhi.models._bundle import (
    ModelBundle,
    TrainingData,
    TrainOptions,
    load_bundle,
    make_forecaster,
    save_bundle,
    train_action,
    train_bundle,
    train_forecaster,
    training_record,
)
from sayhi.models._context import ContextOptions
from sayhi.models._store import read_manifest, staged_folder, versions, write_manifest
from sayhi.models._trees import TreeEnsemble
from sayhi.models._window_model import (
    WindowClassifier,
    WindowOptions,
    fit_window_classifier,
    load_window_arrays,
    save_window_arrays,
)
from sayhi.models.action import (
    ActionScorer,
    SearchOptions,
    load_action_classifier,
    make_action_classifier,
    save_action_classifier,
    search_action_classifier,
)
from sayhi.models.forecast import (
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    ForecastScores,
    ZeroVelocityForecaster,
    forecast_errors,
    load_forecaster,
    save_forecaster,
)

__all__ = [
    "read_manifest", "staged_folder", "versions", "write_manifest",
    # window classifier (sayhi's policy)
    "ContextOptions", "TreeEnsemble", "WindowClassifier", "WindowOptions",
    "fit_window_classifier", "load_window_arrays", "save_window_arrays",
    # bundle and action classifier
    "ModelBundle", "TrainingData", "TrainOptions", "train_action", "train_forecaster",
    "training_record", "load_bundle", "make_forecaster", "save_bundle",
    "train_bundle", "ActionScorer", "SearchOptions", "load_action_classifier",
    "make_action_classifier", "save_action_classifier", "search_action_classifier",
    # forecast
    "BlockRNNForecaster", "ConstantVelocityForecaster", "ForecastScores",
    "ZeroVelocityForecaster", "forecast_errors", "load_forecaster", "save_forecaster",
]  # fmt: skip
