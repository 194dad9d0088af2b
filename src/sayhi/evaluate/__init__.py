"""Evaluation: the paper's tables, event metrics, baselines, plots and reports."""

from sayhi.evaluate._baselines import (
    ShortcutBaseline,
    furhat_rule,
    median_wait_s,
    wait_then_speak,
)
from sayhi.evaluate._bootstrap import (
    FIGURES,
    Interval,
    RuleRecords,
    bootstrap_figures,
    concat_records,
    paired_difference,
    score_rule,
)
from sayhi.evaluate._compare import (
    HEADLINE,
    compare,
    comparison_rows,
    kfold_comparison,
    policy_runs,
    standard_rules,
)
from sayhi.evaluate._events import (
    EventSummary,
    InteractionEvents,
    interaction_events,
    summarise_events,
)
from sayhi.evaluate._metrics import (
    PAPER_FORECAST_RMSE,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    ClassificationReport,
    confusion,
    report_from_confusion,
)
from sayhi.evaluate._policy_training import (
    PolicyOptions,
    RuleFigures,
    grouped_folds,
    out_of_fold_scores,
    rule_figures,
    train_policy,
    tune_commit_rule,
)

__all__ = [
    "HEADLINE", "compare", "comparison_rows", "kfold_comparison", "policy_runs", "standard_rules",
    "PolicyOptions", "RuleFigures", "ShortcutBaseline", "grouped_folds", "out_of_fold_scores",
    "rule_figures", "train_policy", "tune_commit_rule",
    "FIGURES", "Interval", "RuleRecords", "bootstrap_figures", "concat_records",
    "paired_difference", "score_rule",
    "ClassificationReport", "EventSummary", "InteractionEvents", "PAPER_FORECAST_RMSE",
    "PAPER_TABLE_II", "PAPER_TABLE_III", "PAPER_TABLE_IV", "PAPER_TABLE_V", "confusion",
    "furhat_rule", "interaction_events", "median_wait_s", "report_from_confusion",
    "summarise_events", "wait_then_speak",
]  # fmt: skip
