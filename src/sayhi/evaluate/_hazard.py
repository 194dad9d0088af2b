"""The hazard policy's model: the probability that a visitor still silent will open.

A discrete-time survival view of the visitor's first word. Every frame at
which the visitor is close (not labelled ``wait``), has not yet spoken and
has not been greeted is *at risk*: one row. The event is the visitor's
first word (user-opened interactions, at ``utterance_frame``); a
robot-opened interaction is censored where the robot greets or the visitor
leaves (its ``speak`` frames are at risk, none has the event). On the risk
set a regularised logistic regression learns

    p_t = P(this visitor opens | still silent and close at frame t, frames <= t),

the probability of a collision if the robot greeted at ``t``: the seconds
since the visitor came close are among its features, so p_t falls for a
visitor who stays silent as the survival of the openers' waiting time
says it should. A second logistic regression gives the probability that
the visitor is not yet close (``wait``). Both read the same causal
per-frame features as sayhi's policy (:func:`sayhi.models.context_features`
without the PCA part: 16 mouth and eye blendshapes, mouth gap and head turn,
detection flags, the distance proxy, their 1-s means, changes and spread,
the seconds since close, the nearest distance so far, and the 3-s mouth and
gaze features), nothing of the simulator's hidden state.

**From probability to action, by an explicit cost.** Scores in ``LABELS``
order are ``listen = (1 - w) p``, ``speak = (1 - w)(1 - p)``, ``wait = w``,
so the commit rule's speak share is ``1 - p``. Greeting now costs a
collision with probability ``p``; waiting one more second costs a visitor
who waits one second of delay with probability ``1 - p``. With a collision
worth ``K`` seconds of delay, greeting is the cheaper action when
``p K <= 1 - p``, i.e. when the speak share reaches ``K / (1 + K)``: the
commit rule's ``threshold`` is that cost (0.8: 4 s, 0.9: 9 s;
:func:`collision_cost_s`), and the suite's one tuning (the same grid and
objective for every kind) chooses it on the training folds.

Where no cue separates openers, ``p`` stays near the openers' share and the
rule the tuning picks does what a shortcut would (greet at a deadline).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.schema import LABELS, N_FEATURES

__all__ = ["HazardOptions", "HazardScorer", "at_risk", "collision_cost_s"]

_LISTEN, _SPEAK, _WAIT = (LABELS.index(k) for k in ("listen", "speak", "wait"))


@dataclass(frozen=True)
class HazardOptions:
    """How the hazard policy's two logistic regressions are fitted.

    ``c``: inverse L2 strength of the opener model (scikit-learn's ``C``);
    ``wait_c``: of the wait model; ``frame_step``: the models learn from
    every ``frame_step``-th frame (neighbouring frames are near copies).
    """

    collision_cost_s: float = 0.5
    #: None: chosen per fit by grouped 3-fold cross-validation (log loss) among ``cs``
    c: float | None = None
    cs: tuple[float, ...] = (0.001, 0.003, 0.01, 0.03, 0.1)
    wait_c: float = 1.0
    frame_step: int = 2

    def check(self) -> None:
        if self.collision_cost_s <= 0:
            raise ConfigError(f"hazard policy: collision_cost_s must be positive, got "
                              f"{self.collision_cost_s}")  # fmt: skip
        if (self.c is not None and self.c <= 0) or self.wait_c <= 0 or min(self.cs) <= 0:
            raise ConfigError(f"hazard policy: c and wait_c must be positive, got {self.c}, "
                              f"{self.wait_c}")  # fmt: skip
        if int(self.frame_step) < 1:
            raise ConfigError(f"hazard policy: frame_step must be at least 1, got {self.frame_step}")


def collision_cost_s(threshold: float, options: HazardOptions = HazardOptions()) -> float:
    """The price of a collision, in seconds of delay, at which greeting once the speak share
    reaches ``threshold`` is the cheaper action (see the module doc); inf at 1."""
    if threshold >= 1.0:
        return float("inf")
    return options.collision_cost_s * threshold / (1.0 - threshold)


def at_risk(interaction) -> np.ndarray:
    """Frames (bool, N) at which the visitor is close, silent and not greeted (see the module doc);
    none for an interaction whose opener is unknown."""
    labels = np.asarray(interaction.labels, dtype=object)
    if interaction.opener == "user":
        u = len(labels) if interaction.utterance_frame is None else int(interaction.utterance_frame)
        return (labels != "wait") & (np.arange(len(labels)) < u)
    if interaction.opener == "robot":
        return labels == "speak"
    return np.zeros(len(labels), dtype=bool)


_NO_PCA_MEAN = np.zeros(N_FEATURES, dtype=np.float32)
_NO_PCA = np.zeros((0, N_FEATURES), dtype=np.float32)


def _features(x: np.ndarray) -> np.ndarray:
    from sayhi.models import context_features

    return context_features(x, _NO_PCA_MEAN, _NO_PCA)


def _logistic(c: float):
    from sklearn.linear_model import LogisticRegression
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    return make_pipeline(StandardScaler(), LogisticRegression(C=c, max_iter=2000))


def _chosen_c(x: np.ndarray, y: np.ndarray, groups: np.ndarray, cs: Sequence[float]) -> float:
    """The ``C`` of ``cs`` with the least held-out log loss over 3 folds of interactions.

    Where the features tell openers from waiters apart, a weak penalty
    wins; where nothing does (no cue), the strongest one, and the
    probability stays near the openers' share.
    """
    from sklearn.metrics import log_loss
    from sklearn.model_selection import GroupKFold

    folds = [(tr, te) for tr, te in GroupKFold(3).split(x, y, groups) if len(set(y[tr])) == 2]
    if not folds:
        return float(min(cs))
    loss = [np.mean([log_loss(y[te], _logistic(c).fit(x[tr], y[tr]).predict_proba(x[te])[:, 1],
                              labels=[False, True]) for tr, te in folds]) for c in cs]  # fmt: skip
    return float(cs[int(np.argmin(loss))])


class HazardScorer:
    """``fit(interactions)`` -> itself; ``scores(features)`` (N, 3) and
    ``open_probability(features)`` (N,) of one interaction's rows (N, 1714)."""

    def __init__(self, options: HazardOptions = HazardOptions()):
        options.check()
        self.options = options

    def fit(self, interactions: Sequence) -> HazardScorer:
        from threadpoolctl import threadpool_limits

        step = slice(None, None, self.options.frame_step)
        feats, risk, opens, wait, ids = [], [], [], [], []
        for k, inter in enumerate(interactions):
            f = _features(inter.features)
            feats.append(f[step])
            risk.append(at_risk(inter)[step])
            opens.append(np.full(len(f), inter.opener == "user")[step])
            wait.append((np.asarray(inter.labels, dtype=object) == "wait")[step])
            ids.append(np.full(len(f), k)[step])
        x, risk, opens, wait, ids = (np.concatenate(a) for a in (feats, risk, opens, wait, ids))
        for what, y in (("frames at risk of both openers", opens[risk]),
                        ("frames labelled wait and others", wait)):  # fmt: skip
            if len(set(y.tolist())) < 2:
                raise ConfigError(f"hazard policy: the training interactions lack {what}")
        with threadpool_limits(1):
            c = self.options.c
            if c is None:
                c = _chosen_c(x[risk], opens[risk], ids[risk], self.options.cs)
            self.c_ = c
            self.opener_ = _logistic(c).fit(x[risk], opens[risk])
            self.wait_ = _logistic(self.options.wait_c).fit(x, wait)
        self.base_rate_ = float(opens[risk].mean())
        return self

    def _both(self, features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        f = _features(features)
        return self.opener_.predict_proba(f)[:, 1], self.wait_.predict_proba(f)[:, 1]

    def open_probability(self, features: np.ndarray) -> np.ndarray:
        """P(the visitor opens | still silent and close) per frame (N,)."""
        return self._both(features)[0]

    def scores(self, features: np.ndarray) -> np.ndarray:
        """Class scores (N, 3) in ``LABELS`` order (see the module doc)."""
        p, w = self._both(features)
        greet, wait = p * self.options.collision_cost_s, 1.0 - p  # expected costs of either
        share = wait / (wait + greet)
        out = np.empty((len(p), 3))
        out[:, _LISTEN], out[:, _SPEAK], out[:, _WAIT] = (1 - w) * (1 - share), (1 - w) * share, w
        return out
