"""Evaluation: the paper's tables, event metrics, baselines, plots and reports.

The names below are imported on first use, so ``sayhi --help`` and the
CLI's option defaults (read from :class:`PolicyOptions`) do not load
scikit-learn, torch and darts.
"""

from __future__ import annotations

from sayhi._lazy import lazy_face

_HOMES = {
    "ShortcutBaseline": "_baselines",
    "furhat_rule": "_baselines",
    "median_wait_s": "_baselines",
    "wait_then_speak": "_baselines",
    "FIGURES": "_bootstrap",
    "Interval": "_bootstrap",
    "RuleRecords": "_bootstrap",
    "bootstrap_figures": "_bootstrap",
    "concat_records": "_bootstrap",
    "paired_difference": "_bootstrap",
    "score_rule": "_bootstrap",
    "HEADLINE": "_compare",
    "compare": "_compare",
    "comparison_rows": "_compare",
    "kfold_comparison": "_compare",
    "policy_runs": "_compare",
    "station_runs": "_compare",
    "standard_rules": "_compare",
    "EventSummary": "_events",
    "InteractionEvents": "_events",
    "PRESETS": "_experiment",
    "compare_policies": "_experiment",
    "evaluate_actions": "_experiment",
    "run_experiment": "_experiment",
    "interaction_events": "_events",
    "summarise_events": "_events",
    "ClassificationReport": "_metrics",
    "PAPER_FORECAST_RMSE": "_metrics",
    "PAPER_TABLE_II": "_metrics",
    "PAPER_TABLE_III": "_metrics",
    "PAPER_TABLE_IV": "_metrics",
    "PAPER_TABLE_V": "_metrics",
    "confusion": "_metrics",
    "report_from_confusion": "_metrics",
    "PolicyOptions": "_options",
    "RuleFigures": "_policy_training",
    "grouped_folds": "_policy_training",
    "out_of_fold_scores": "_policy_training",
    "rule_figures": "_policy_training",
    "train_policy": "_policy_training",
    "suite_curves_plot": "_plots",
    "suite_reliability_plot": "_plots",
    "HazardOptions": "_hazard",
    "HazardScorer": "_hazard",
    "calibration": "_calibration",
    "calibration_rows": "_suite",
    "check_kinds": "_suite",
    "KINDS": "_suite",
    "QUICK_SUITE": "_suite",
    "PaperScores": "_suite",
    "ScoredPolicy": "_suite",
    "SuiteOptions": "_suite",
    "run_suite": "_suite",
    "suite_rows": "_suite",
    "tune_commit_rule": "_policy_training",
}

__all__ = sorted(_HOMES)

__getattr__, __dir__ = lazy_face(__name__, _HOMES)
