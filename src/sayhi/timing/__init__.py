"""The timing classifier (streaming forecast-then-classify, smoothing) and policies."""

from sayhi.timing._classifier import Decision, TimingClassifier, TimingRun
from sayhi.timing._policy import Policy, load_policy, policy_kinds, register_policy_loader
from sayhi.timing._smoothing import Smoother, Smoothing, smooth

__all__ = [
    "Decision", "Policy", "Smoother", "Smoothing", "TimingClassifier", "TimingRun",
    "load_policy", "policy_kinds", "register_policy_loader", "smooth",
]  # fmt: skip
