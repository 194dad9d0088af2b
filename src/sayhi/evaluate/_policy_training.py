"""Training sayhi's timing policy: the window classifier, then its commit rule.

The commit rule is tuned on the training interactions only: grouped folds
(by interaction) give every training interaction scores from a classifier
that did not see it; every rule of the grid is scored on them by the event
metrics a visitor would feel, and the best is kept. Then the classifier is
fitted on all training interactions. The test interactions are never used.

Objective, over the out-of-fold interactions, following issue 8's targets
and the principle that listening costs a visitor nothing while greeting over
one does:

1. among the rules that meet every target (collisions, i.e. greeting before
   a user who opens, at most ``max_collision``; ready, i.e. listening when
   the user speaks, for at least ``min_ready`` of the user openers;
   robot-opened median greeting delay at most ``max_delay_s``; at most
   ``max_missed`` of the robot openers never greeted): the fewest collisions
   plus premature greetings (before a waiting visitor came close), ties
   broken by the cost below;
2. if none does: among the rules *safe for openers* (collision and ready
   targets met), the least robot-side cost = missed + premature + 0.1 x the
   mean absolute greeting delay in seconds (missed counted as 10 s);
3. if none is safe: the least cost = collisions + missed + premature + 0.1 x
   that delay (the objective of earlier versions, without the ready filter).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.evaluate._events import interaction_events
from sayhi.evaluate._options import PolicyOptions
from sayhi.models import fit_window_classifier
from sayhi.schema import LABELS
from sayhi.timing import CommitRule, WindowPolicy, commit_actions

__all__ = [
    "PolicyOptions",
    "RuleFigures",
    "grouped_folds",
    "out_of_fold_scores",
    "rule_figures",
    "train_policy",
    "tune_and_fit",
    "tune_commit_rule",
]

_NAMES = np.asarray(LABELS, dtype=object)


@dataclass(frozen=True)
class RuleFigures:
    """Out-of-fold event figures of one commit rule (rates 0..1, seconds)."""

    collision: float
    ready: float
    missed: float
    premature: float
    median_delay_s: float
    cost: float

    def safe(self, options: PolicyOptions) -> bool:
        """Whether the rule meets the collision and ready targets of ``options``."""
        return self.collision <= options.max_collision and self.ready >= options.min_ready

    def acceptable(self, options: PolicyOptions) -> bool:
        """Whether it also meets the delay and missed targets."""
        return (self.safe(options) and self.missed <= options.max_missed
                and self.median_delay_s <= options.max_delay_s)  # fmt: skip

    @property
    def robot_cost(self) -> float:
        """Missed + premature + 0.1 x mean absolute delay: the cost less collisions."""
        return self.cost - self.collision


def rule_figures(interactions, scores, rule: CommitRule) -> RuleFigures:
    """Event figures of one rule over interactions with out-of-fold scores."""
    collisions, ready, missed, premature, delays = [], [], [], [], []
    for inter, sc in zip(interactions, scores, strict=True):
        acts = _NAMES[commit_actions(sc, rule)]
        ev = interaction_events(inter.interaction_id, inter.opener, acts, inter.labels,
                                inter.utterance_frame)  # fmt: skip
        if inter.opener == "user":
            collisions.append(ev.collision)
            ready.append(ev.ready)
        elif inter.opener == "robot":
            missed.append(ev.missed)
            premature.append(not ev.missed and ev.delay_s < 0)
            if not ev.missed:
                delays.append(ev.delay_s)
    mean = lambda xs: float(np.mean(xs)) if xs else 0.0  # noqa: E731
    abs_delay = mean([min(abs(d), 10.0) for d in delays] + [10.0] * int(sum(missed)))
    cost = mean(collisions) + mean(missed) + mean(premature) + 0.1 * abs_delay
    median = float(np.median(delays)) if delays else float("inf")
    return RuleFigures(mean(collisions), mean(ready) if ready else 1.0, mean(missed),
                       mean(premature), median, cost)  # fmt: skip


def tune_commit_rule(interactions: Sequence, scores: Sequence[np.ndarray],
                     options: PolicyOptions = PolicyOptions()) -> tuple[CommitRule, dict]:  # fmt: skip
    """The best rule of the grid by the module's objective.

    ``scores[k]`` are classifier scores (N_k, 3) for ``interactions[k]`` from a
    model that was not trained on it. Returns the rule and a JSON-ready
    record of its out-of-fold figures and of the grid.
    """
    results = [(rule, rule_figures(interactions, scores, rule)) for rule in options.rules()]
    ok = [r for r in results if r[1].acceptable(options)]
    safe = [r for r in results if r[1].safe(options)]
    if ok:
        rule, fig = min(ok, key=lambda r: (r[1].collision + r[1].premature, r[1].cost))
    elif safe:
        rule, fig = min(safe, key=lambda r: (r[1].robot_cost, r[1].collision))
    else:
        rule, fig = min(results, key=lambda r: (r[1].cost, -r[1].ready))
    record = {k: (None if v == float("inf") else round(v, 4)) for k, v in asdict(fig).items()}
    return rule, {**record, "chosen_by": "targets met" if ok else "safe" if safe else "cost",
                  "n_rules": len(results), "n_acceptable": len(ok), "n_safe": len(safe),
                  "ready_rate": record["ready"]}  # fmt: skip


def grouped_folds(interactions: Sequence, k: int, seed: int = 0) -> list[np.ndarray]:
    """k folds of interaction indices, each with its share of either opener."""
    rng = np.random.default_rng(seed)
    openers = np.array([i.opener for i in interactions], dtype=object)
    order = np.concatenate([rng.permutation(np.flatnonzero(openers == o))
                            for o in dict.fromkeys(openers)])  # fmt: skip
    return [order[i::k] for i in range(k)]


def _window_fit(options: PolicyOptions) -> Callable:
    return lambda inters: fit_window_classifier(inters, options.window)


def out_of_fold_scores(interactions: Sequence, options: PolicyOptions = PolicyOptions(),
                       progress: Callable[[str], None] = print,
                       fit: Callable | None = None) -> list[np.ndarray]:  # fmt: skip
    """Scores (N_k, 3) of every interaction from a classifier fitted on the other folds.

    ``fit(interactions)`` returns a fitted model with ``scores(features)``;
    by default the window classifier of ``options``.
    """
    fit = fit or _window_fit(options)
    interactions = list(interactions)
    oof: list = [None] * len(interactions)
    for k, held in enumerate(grouped_folds(interactions, options.folds, options.window.seed)):
        progress(f"classifier, fold {k + 1} of {options.folds} (for the commit rule)")
        held_set = set(held.tolist())
        model = fit([i for j, i in enumerate(interactions) if j not in held_set])
        for j in held:
            oof[j] = model.scores(interactions[j].features)
    return oof


def tune_and_fit(interactions: Sequence, fit: Callable, options: PolicyOptions = PolicyOptions(),
                 progress: Callable[[str], None] = print) -> tuple[object, CommitRule, dict]:  # fmt: skip
    """Tune a commit rule on out-of-fold scores of ``fit``'s models, then fit on all.

    The one tuning every policy kind gets (sayhi's policy, the shortcut
    baselines, the paper's pipeline in ``sayhi benchmark --suite``): the
    same folds, grid and objective. Returns ``(model, rule, record)``.

    Raises
    ------
    ConfigError
        If the options cannot train (checked before any training), or there
        are fewer interactions than folds.
    """
    options.check()
    interactions = list(interactions)
    if len(interactions) < options.folds:
        raise ConfigError(f"policy: {len(interactions)} training interactions for "
                          f"{options.folds} folds")  # fmt: skip
    t0 = time.perf_counter()
    oof = out_of_fold_scores(interactions, options, progress, fit)
    rule, tuned = tune_commit_rule(interactions, oof, options)
    t_tune = time.perf_counter() - t0
    progress(f"classifier on all {len(interactions)} training interactions")
    t0 = time.perf_counter()
    model = fit(interactions)
    record = {
        "n_interactions": len(interactions),
        "n_frames": int(sum(len(i) for i in interactions)), "folds": options.folds,
        "commit_rule_tuning": tuned,
        "seconds": {"folds_and_tuning": round(t_tune, 1),
                    "final_fit": round(time.perf_counter() - t0, 1)},
    }  # fmt: skip
    return model, rule, record


def train_policy(interactions: Sequence, options: PolicyOptions = PolicyOptions(),
                 progress: Callable[[str], None] = print) -> tuple[WindowPolicy, dict]:  # fmt: skip
    """Train the window policy on training interactions only (:func:`tune_and_fit`).

    Returns
    -------
    policy : WindowPolicy
    training : dict
        JSON-ready record: options, the tuned rule and its out-of-fold figures,
        seconds.

    Raises
    ------
    ConfigError
        If the options cannot train (checked before any training), or there
        are fewer interactions than folds.
    """
    model, rule, record = tune_and_fit(interactions, _window_fit(options), options, progress)
    return WindowPolicy(model, rule), {"policy": "window", **record}
