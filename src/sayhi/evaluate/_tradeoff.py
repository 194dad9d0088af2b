"""Trade-off curves of a commit rule: collisions against greeting delay, per threshold (pure).

A policy judged at one operating point may only have been given a good
point. Sweeping the commit rule's ``threshold`` (the mean speak share at
which the robot greets) with its other knobs as tuned gives one point per
threshold: the collision rate over the visitors who open, against the
median robot-opened greeting delay (a missed greeting counted as *never*).
A higher threshold greets no earlier on any interaction, so collisions do
not rise and the delay does not fall along the curve.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from sayhi.evaluate._events import delays_counting_missed, interaction_events
from sayhi.schema import LABELS
from sayhi.timing import CommitRule, commit_actions

__all__ = ["THRESHOLDS", "tradeoff_curve"]

_NAMES = np.asarray(LABELS, dtype=object)
#: Thresholds of a curve: 0 to 1 in steps of 0.05.
THRESHOLDS = tuple(round(0.05 * k, 2) for k in range(21))


def _point(interactions: Sequence, scores: Sequence[np.ndarray], rule: CommitRule) -> dict:
    events = [interaction_events(i.interaction_id, i.opener, _NAMES[commit_actions(s, rule)],
                                 i.labels, i.utterance_frame)
              for i, s in zip(interactions, scores, strict=True) if i.opener != "unknown"]  # fmt: skip
    user = [e for e in events if e.opener == "user"]
    delays = delays_counting_missed(events)
    median = float(np.median(delays)) if len(delays) else float("nan")
    greeted_2s = float(np.mean(delays <= 2.0)) if len(delays) else None
    return {
        "threshold": rule.threshold,
        "collision_rate": float(np.mean([e.collision for e in user])) if user else None,
        "ready_rate": float(np.mean([e.ready for e in user])) if user else None,
        "median_delay_s": "never" if median == np.inf else round(median, 4),
        "greeted_2s_rate": greeted_2s,
    }


def tradeoff_curve(interactions: Sequence, scores: Sequence[np.ndarray], rule: CommitRule,
                   thresholds: Sequence[float] = THRESHOLDS) -> list[dict]:  # fmt: skip
    """One point per threshold (JSON-ready), the rule's other knobs kept.

    ``scores[k]`` are the classifier's scores (N_k, 3) of ``interactions[k]``.
    """
    return [_point(interactions, scores, replace(rule, threshold=float(t))) for t in thresholds]
