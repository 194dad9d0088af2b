"""The timing classifier (streaming forecast-then-classify, smoothing), policies, the station's conduct."""

from sayhi.timing._classifier import Decision, TimingClassifier, TimingRun
from sayhi.timing._conduct import (
    LIVE_SMOOTHING,
    Conduct,
    ConductOptions,
    conducted_states,
    session_start_frame,
)
from sayhi.timing._policy import (
    Policy,
    check_policy_parts,
    load_policy,
    policy_kinds,
    register_policy_loader,
)
from sayhi.timing._smoothing import Smoother, Smoothing, smooth
from sayhi.timing._window_policy import (
    CommitRule,
    WindowPolicy,
    commit_actions,
    load_window_policy,
    save_window_policy,
)

__all__ = [
    "CommitRule", "Conduct", "ConductOptions", "Decision", "LIVE_SMOOTHING", "Policy",
    "WindowPolicy", "commit_actions", "conducted_states", "load_window_policy",
    "save_window_policy", "session_start_frame", "Smoother", "Smoothing", "TimingClassifier",
    "TimingRun", "check_policy_parts", "load_policy", "policy_kinds", "register_policy_loader", "smooth",
]  # fmt: skip
