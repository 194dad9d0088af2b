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
from sayhi.models._skops import load_skops
from sayhi.models._store import (
    file_hashes,
    listed_file,
    read_manifest,
    staged_folder,
    verify_files,
    versions,
    write_manifest,
)
from sayhi.models._trees import TreeEnsemble
from sayhi.models._trusted import register_content_check, register_trusted_types, trusted_types
from sayhi.models._verify import FolderReport, verify_model_folder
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
from sayhi.models.greeting import (
    GREETING_TYPES,
    Greeting,
    GreetingClassifier,
    GreetingEvaluation,
    choose_greeting,
    evaluate_greeting_classifier,
    load_greeting_classifier,
    save_greeting_classifier,
    train_greeting_classifier,
)

__all__ = [
    "read_manifest", "staged_folder", "versions", "write_manifest",
    # model folders that are safe to share
    "file_hashes", "listed_file", "verify_files", "register_content_check",
    "register_trusted_types", "trusted_types", "FolderReport", "verify_model_folder", "load_skops",
    # window classifier (sayhi's policy)
    "ContextOptions", "TreeEnsemble", "WindowClassifier", "WindowOptions",
    "fit_window_classifier", "load_window_arrays", "save_window_arrays",
    # bundle and action classifier
    "ModelBundle", "TrainingData", "TrainOptions", "train_action", "train_forecaster",
    "training_record", "load_bundle", "make_forecaster", "save_bundle",
    "train_bundle", "ActionScorer", "SearchOptions", "load_action_classifier",
    "make_action_classifier", "save_action_classifier", "search_action_classifier",
    # type classifier (greetings)
    "GREETING_TYPES", "Greeting", "GreetingClassifier", "GreetingEvaluation", "choose_greeting",
    "evaluate_greeting_classifier", "load_greeting_classifier", "save_greeting_classifier",
    "train_greeting_classifier",
    # forecast
    "BlockRNNForecaster", "ConstantVelocityForecaster", "ForecastScores",
    "ZeroVelocityForecaster", "forecast_errors", "load_forecaster", "save_forecaster",
]  # fmt: skip
