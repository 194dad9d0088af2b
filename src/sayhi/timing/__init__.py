"""The timing classifier (streaming forecast-then-classify, smoothing) and policies."""

from sayhi.timing._classifier import Decision, TimingClassifier, TimingRun
from sayhi.timing._policy import Policy, load_policy, policy_kinds, register_policy_loader
from sayhi.timing._smoothing import Smoother, Smoothing, smooth
from sayhi.timing._window_policy import (
    CommitRule,
    WindowPolicy,
    commit_actions,
    load_window_policy,
    save_window_policy,
)

__all__ = [
    "CommitRule", "Decision", "Policy", "WindowPolicy", "commit_actions", "load_window_policy",
    "save_window_policy", "Smoother", "Smoothing", "TimingClassifier", "TimingRun",
    "load_policy", "policy_kinds", "register_policy_loader", "smooth",
]  # fmt: skip
