"""Models: pose forecaster, action classifier, and their storage on disk.

Parts: ``_options`` (training options, light), ``_bundle`` (the paper's
timing model: forecaster + action classifier), ``action`` (the action
classifier, scikit-learn), ``forecast`` (BlockRNN via darts/torch and the
baselines), ``greeting`` (the type classifier), ``_window_model``,
``_context``, ``_trees`` (sayhi's window classifier), ``_store``,
``_skops``, ``_trusted``, ``_verify`` (model folders safe to share).

The names below are imported on first use, so ``sayhi --help`` and the
CLI's option defaults (read from :class:`TrainOptions`) do not load
scikit-learn, torch and darts.
"""

from __future__ import annotations

from sayhi._lazy import lazy_face

_HOMES = {
    "ModelBundle": "_bundle",
    "TrainingData": "_bundle",
    "load_bundle": "_bundle",
    "make_forecaster": "_bundle",
    "save_bundle": "_bundle",
    "train_action": "_bundle",
    "train_bundle": "_bundle",
    "train_forecaster": "_bundle",
    "training_record": "_bundle",
    "ContextOptions": "_context",
    "context_features": "_context",
    "read_greeting_examples": "_greeting_data",
    "SearchOptions": "_options",
    "TrainOptions": "_options",
    "load_skops": "_skops",
    "file_hashes": "_store",
    "listed_file": "_store",
    "read_manifest": "_store",
    "staged_folder": "_store",
    "verify_files": "_store",
    "versions": "_store",
    "write_manifest": "_store",
    "TreeEnsemble": "_trees",
    "register_content_check": "_trusted",
    "register_trusted_types": "_trusted",
    "trusted_types": "_trusted",
    "FolderReport": "_verify",
    "verify_model_folder": "_verify",
    "WindowClassifier": "_window_model",
    "WindowOptions": "_window_model",
    "fit_window_classifier": "_window_model",
    "load_window_arrays": "_window_model",
    "save_window_arrays": "_window_model",
    "ActionScorer": "action",
    "load_action_classifier": "action",
    "make_action_classifier": "action",
    "save_action_classifier": "action",
    "search_action_classifier": "action",
    "BlockRNNForecaster": "forecast",
    "ConstantVelocityForecaster": "forecast",
    "ForecastScores": "forecast",
    "ZeroVelocityForecaster": "forecast",
    "forecast_errors": "forecast",
    "load_forecaster": "forecast",
    "save_forecaster": "forecast",
    "GREETING_TYPES": "greeting",
    "Greeting": "greeting",
    "GreetingClassifier": "greeting",
    "GreetingEvaluation": "greeting",
    "choose_greeting": "greeting",
    "evaluate_greeting_classifier": "greeting",
    "load_greeting_classifier": "greeting",
    "save_greeting_classifier": "greeting",
    "train_greeting_classifier": "greeting",
}

__all__ = sorted(_HOMES)

__getattr__, __dir__ = lazy_face(__name__, _HOMES)
