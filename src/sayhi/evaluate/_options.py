"""Options of policy training, light to import (no scikit-learn, torch or darts).

The CLI reads its defaults from :class:`PolicyOptions` at import, so
``sayhi --help`` stays fast; :mod:`sayhi.evaluate._policy_training`
re-exports it where it was.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

from sayhi.errors import ConfigError
from sayhi.models import WindowOptions
from sayhi.timing import CommitRule

__all__ = ["PolicyOptions"]


@dataclass(frozen=True)
class PolicyOptions:
    """How to train the window policy.

    Parameters
    ----------
    window : WindowOptions
        The classifier.
    folds : int
        Grouped folds over the training interactions for tuning the commit
        rule (5: each out-of-fold classifier sees 80 % of them, nearer the
        final one's strength than with 3).
    max_collision : float
        A safe rule greets before at most this share of the user openers
        (15 %: issue 8's target of 20 % less a margin, because the rule
        chosen among many flatters its out-of-fold figures)
    min_ready : float
        and is ready for at least this share of them; an acceptable one also
    max_delay_s : float
        has a robot-opened median greeting delay of at most this (1.5 s:
        issue 8's target of 2 s less a margin, for the same reason: the
        chosen rules' held-out delays came out 0.3-0.7 s above their
        out-of-fold ones, docs/policy.md),
    max_missed : float
        and never greets at most this share of the robot openers.
    min_close_s, evidence_frames, threshold, max_wait_s, speak_lead_s, listen_delay_s : tuple
        The grid of the commit rule (without ``max_wait_s`` the two shifts
        of its deadline do not apply and are only tried at 0).
    """

    window: WindowOptions = field(default_factory=WindowOptions)
    folds: int = 5
    max_collision: float = 0.15
    min_ready: float = 0.8
    max_delay_s: float = 1.5
    max_missed: float = 0.1
    min_close_s: tuple[float, ...] = (0.0, 1.0)
    evidence_frames: tuple[int, ...] = (10, 20, 30)
    threshold: tuple[float, ...] = (0.8, 0.85, 0.9, 1.0)
    max_wait_s: tuple[float | None, ...] = (None, 2.0, 4.0, 6.0, 8.0, 10.0)
    speak_lead_s: tuple[float, ...] = (0.0, 2.0, 4.0)
    listen_delay_s: tuple[float, ...] = (0.0, 2.0, 4.0, 8.0, 16.0)

    def check(self) -> None:
        """Raise ConfigError for settings that cannot train (before any training)."""
        self.window.check()
        if self.folds < 2:
            raise ConfigError(f"policy: folds must be at least 2, got {self.folds}")
        for name in ("max_collision", "min_ready", "max_missed"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"policy: {name} must be in [0, 1], got {getattr(self, name)}")
        if self.max_delay_s < 0:
            raise ConfigError(f"policy: max_delay_s must be 0 or more, got {self.max_delay_s}")
        self.rules()

    def rules(self) -> list[CommitRule]:
        out = []
        for m, e, t, w, a, b in itertools.product(
            self.min_close_s, self.evidence_frames, self.threshold, self.max_wait_s,
            self.speak_lead_s, self.listen_delay_s,
        ):  # fmt: skip
            if w is None and (a, b) == (self.speak_lead_s[0], self.listen_delay_s[0]):
                out.append(CommitRule(m, e, t, None))
            elif w is not None and w >= m:
                out.append(CommitRule(m, e, t, w, a, b))
        if not out:
            raise ConfigError("policy: the commit-rule grid is empty")
        return out
