"""Training sayhi's timing policy: the window classifier, then its commit rule.

The commit rule is tuned on the training interactions only: grouped folds
(by interaction) give every training interaction scores from a classifier
that did not see it; every rule of the grid is scored on them by the event
metrics a visitor would feel, and the best is kept. Then the classifier is
fitted on all training interactions. The test interactions are never used.

Objective (smaller is better), over the out-of-fold interactions:
collisions + missed greetings + premature greetings + 0.1 x the mean
absolute greeting delay in seconds (capped at 10 s), among rules that keep
the robot ready (listening when the user speaks) in at least ``min_ready``
of the user-opened interactions.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from sayhi.errors import ConfigError
from sayhi.evaluate._events import interaction_events
from sayhi.models import WindowOptions, fit_window_classifier
from sayhi.schema import LABELS
from sayhi.timing import CommitRule, WindowPolicy, commit_actions

__all__ = ["PolicyOptions", "grouped_folds", "train_policy", "tune_commit_rule"]

_NAMES = np.asarray(LABELS, dtype=object)


@dataclass(frozen=True)
class PolicyOptions:
    """How to train the window policy.

    Parameters
    ----------
    window : WindowOptions
        The classifier.
    folds : int
        Grouped folds over the training interactions for tuning the commit rule.
    min_ready : float
        Keep only rules that are ready for at least this share of user openers.
    min_close_s, evidence_frames, threshold, max_wait_s : tuple
        The grid of the commit rule.
    """

    window: WindowOptions = field(default_factory=WindowOptions)
    folds: int = 3
    min_ready: float = 0.8
    min_close_s: tuple[float, ...] = (0.0, 0.5, 1.0, 1.5, 2.0, 3.0)
    evidence_frames: tuple[int, ...] = (5, 10, 20)
    threshold: tuple[float, ...] = (0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8)
    max_wait_s: tuple[float | None, ...] = (None, 3.0, 4.0, 6.0)

    def check(self) -> None:
        """Raise ConfigError for settings that cannot train (before any training)."""
        self.window.check()
        if self.folds < 2:
            raise ConfigError(f"policy: folds must be at least 2, got {self.folds}")
        if not 0.0 <= self.min_ready <= 1.0:
            raise ConfigError(f"policy: min_ready must be in [0, 1], got {self.min_ready}")
        self.rules()

    def rules(self) -> list[CommitRule]:
        out = []
        for m, e, t, w in itertools.product(self.min_close_s, self.evidence_frames,
                                            self.threshold, self.max_wait_s):  # fmt: skip
            if w is None or w >= m:
                out.append(CommitRule(m, e, t, w))
        if not out:
            raise ConfigError("policy: the commit-rule grid is empty")
        return out


def _cost(interactions, scores, rule: CommitRule) -> tuple[float, float]:
    """(cost, ready rate) of one rule over interactions with out-of-fold scores."""
    collisions, ready, bad_robot, delays = [], [], [], []
    for inter, sc in zip(interactions, scores, strict=True):
        acts = _NAMES[commit_actions(sc, rule)]
        ev = interaction_events(inter.interaction_id, inter.opener, acts, inter.labels,
                                inter.utterance_frame)  # fmt: skip
        if inter.opener == "user":
            collisions.append(ev.collision)
            ready.append(ev.ready)
        elif inter.opener == "robot":
            bad_robot.append(ev.missed or ev.delay_s < 0)
            delays.append(10.0 if ev.missed else min(abs(ev.delay_s), 10.0))
    mean = lambda xs: float(np.mean(xs)) if xs else 0.0  # noqa: E731
    cost = mean(collisions) + mean(bad_robot) + 0.1 * mean(delays)
    return cost, mean(ready) if ready else 1.0


def tune_commit_rule(interactions: Sequence, scores: Sequence[np.ndarray],
                     options: PolicyOptions = PolicyOptions()) -> tuple[CommitRule, dict]:  # fmt: skip
    """The rule of the grid with the least cost among those ready often enough.

    ``scores[k]`` are classifier scores (N_k, 3) for ``interactions[k]`` from a
    model that was not trained on it. Returns the rule and its figures.
    """
    results = [(rule, *_cost(interactions, scores, rule)) for rule in options.rules()]
    ok = [r for r in results if r[2] >= options.min_ready] or results
    rule, cost, ready = min(ok, key=lambda r: (r[1], -r[2]))
    return rule, {"cost": cost, "ready_rate": ready, "n_rules": len(results),
                  "n_ready_enough": len([r for r in results if r[2] >= options.min_ready])}


def grouped_folds(interactions: Sequence, k: int, seed: int = 0) -> list[np.ndarray]:
    """k folds of interaction indices, each with its share of either opener."""
    rng = np.random.default_rng(seed)
    openers = np.array([i.opener for i in interactions], dtype=object)
    order = np.concatenate([rng.permutation(np.flatnonzero(openers == o))
                            for o in dict.fromkeys(openers)])  # fmt: skip
    return [order[i::k] for i in range(k)]


def train_policy(interactions: Sequence, options: PolicyOptions = PolicyOptions(),
                 progress: Callable[[str], None] = print) -> tuple[WindowPolicy, dict]:  # fmt: skip
    """Train the window policy on training interactions only.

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
    options.check()
    interactions = list(interactions)
    if len(interactions) < options.folds:
        raise ConfigError(f"policy: {len(interactions)} training interactions for "
                          f"{options.folds} folds")  # fmt: skip
    t0 = time.perf_counter()
    oof: list = [None] * len(interactions)
    for k, held in enumerate(grouped_folds(interactions, options.folds, options.window.seed)):
        progress(f"window classifier, fold {k + 1} of {options.folds} (for the commit rule)")
        held_set = set(held.tolist())
        fit_on = [i for j, i in enumerate(interactions) if j not in held_set]
        model = fit_window_classifier(fit_on, options.window)
        for j in held:
            oof[j] = model.scores(interactions[j].features)
    rule, tuned = tune_commit_rule(interactions, oof, options)
    t_tune = time.perf_counter() - t0
    progress(f"window classifier on all {len(interactions)} training interactions")
    t0 = time.perf_counter()
    model = fit_window_classifier(interactions, options.window)
    record = {
        "policy": "window", "n_interactions": len(interactions),
        "n_frames": int(sum(len(i) for i in interactions)), "folds": options.folds,
        "commit_rule_tuning": tuned,
        "seconds": {"folds_and_tuning": round(t_tune, 1),
                    "final_fit": round(time.perf_counter() - t0, 1)},
    }  # fmt: skip
    return WindowPolicy(model, rule), record
