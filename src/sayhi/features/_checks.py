"""The paper's pre-processing rules as checks with settable thresholds: pure.

The paper keeps an interaction only if (1) it has a single user, (2) the user
is fully visible in the front camera, and (3) the user is in the entrance area
when the recording begins. Each rule becomes a check over the extracted
frames; each returns whether it passed and, if not, why, with the numbers.

"Entrance area" is read as "far from the robot": the schema's distance proxy
(:func:`sayhi.schema.distance_m`) over the first seconds must be at least
``entrance_min_m``, or nobody is visible yet (the user has not come in).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError
from sayhi.schema import FPS, PARTS, POSE_LANDMARKS, POSE_SLICE, VISIBILITY_THRESHOLD, distance_m

__all__ = ["CheckOptions", "CheckResult", "run_checks", "run_checks_on", "CHECKS"]

CHECKS = ("single_user", "fully_visible", "entrance_at_start")


@dataclass(frozen=True)
class CheckOptions:
    """Thresholds of the pre-processing checks.

    Parameters
    ----------
    max_multi_person_fraction : float
        single_user: at most this fraction of frames may show more than one person.
    visible_landmarks : tuple of str
        fully_visible: pose landmarks that must be visible (visibility ≥
        ``visibility_threshold`` and inside the image).
    min_fully_visible_fraction : float
        fully_visible: fraction of frames with a pose in which all of them must be.
    start_window_s : float
        entrance_at_start: length of the opening window.
    entrance_min_m : float
        entrance_at_start: median distance proxy in the window must be at least this.
    enabled : tuple of str
        Which checks run.
    """

    max_multi_person_fraction: float = option(
        0.05, "--check single_user: max fraction of frames with 2+ tracked people.",
        flag="--max-multi-person")  # fmt: skip
    visible_landmarks: tuple[str, ...] = (
        "nose", "left_shoulder", "right_shoulder", "left_hip", "right_hip",
    )  # fmt: skip
    min_fully_visible_fraction: float = option(
        0.8, "--check fully_visible: min fraction of frames with nose, shoulders, hips seen.",
        flag="--min-fully-visible")  # fmt: skip
    visibility_threshold: float = VISIBILITY_THRESHOLD
    start_window_s: float = option(1.0, "--check entrance_at_start: window (s).",
                                   flag="--start-window")  # fmt: skip
    entrance_min_m: float = option(
        2.0, "--check entrance_at_start: min distance (m) in the first --start-window seconds."
    )
    enabled: tuple[str, ...] = CHECKS

    def __post_init__(self):
        unknown = [c for c in self.enabled if c not in CHECKS]
        if unknown:
            raise ConfigError(f"unknown check {unknown[0]!r}; known: {', '.join(CHECKS)}")
        bad = [n for n in self.visible_landmarks if n not in POSE_LANDMARKS]
        if bad:
            raise ConfigError(f"unknown pose landmark {bad[0]!r} in visible_landmarks")
        for name in ("max_multi_person_fraction", "min_fully_visible_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f"{name} must be in [0, 1], got {getattr(self, name)!r}")
        if self.start_window_s <= 0:
            raise ConfigError(f"start_window_s must be positive, got {self.start_window_s!r}")


@dataclass(frozen=True)
class CheckResult:
    """One check's verdict."""

    name: str
    passed: bool
    reason: str


def _frame_runs(frames: np.ndarray, limit: int = 3) -> str:
    """``"12-40 (1.2-4.0 s), 55-61 (5.5-6.1 s)"``: runs of consecutive frame indices."""
    if not len(frames):
        return ""
    breaks = np.flatnonzero(np.diff(frames) > 1)
    starts = np.r_[frames[0], frames[breaks + 1]]
    ends = np.r_[frames[breaks], frames[-1]]
    runs = [f"{a}-{b} ({a / FPS:.1f}-{b / FPS:.1f} s)" for a, b in zip(starts, ends, strict=True)]
    more = f" and {len(runs) - limit} more" if len(runs) > limit else ""
    return ", ".join(runs[:limit]) + more


def _single_user(n_people: np.ndarray, o: CheckOptions) -> CheckResult:
    multi = np.flatnonzero(n_people > 1)
    frac = len(multi) / len(n_people) if len(n_people) else 0.0
    ok = frac <= o.max_multi_person_fraction
    reason = (
        f"{frac:.0%} of frames show more than one person (tracked, or seen by the pose "
        "model, the face scan or the person detector) "
        f"({'≤' if ok else '>'} {o.max_multi_person_fraction:.0%} allowed)"
    )
    if len(multi):
        reason += f"; up to {int(n_people.max())} people in frames {_frame_runs(multi)}"
    if not ok:
        reason += " (--people all writes one interaction per person instead)"
    return CheckResult("single_user", ok, reason)


def _visible(features: np.ndarray, detected: np.ndarray, o: CheckOptions) -> np.ndarray:
    """(frames with a pose, landmarks): each of ``visible_landmarks`` visible and inside."""
    has_pose = detected[:, list(PARTS).index("pose")]
    pose = features[has_pose][:, POSE_SLICE].reshape(-1, 33, 4)  # -> (N, 33, xyzv)
    sel = pose[:, [POSE_LANDMARKS.index(n) for n in o.visible_landmarks]]
    inside = (sel[..., 0] >= 0) & (sel[..., 0] <= 1) & (sel[..., 1] >= 0) & (sel[..., 1] <= 1)
    return (sel[..., 3] >= o.visibility_threshold) & inside


def _fully_visible(visible: np.ndarray, o: CheckOptions) -> CheckResult:
    if not len(visible):
        return CheckResult("fully_visible", False, "no body pose was found in any frame")
    full = visible.all(axis=1)
    frac = float(full.mean())
    ok = frac >= o.min_fully_visible_fraction
    worst = o.visible_landmarks[int(np.argmin(visible.mean(axis=0)))]
    reason = (
        f"{', '.join(o.visible_landmarks)} all visible in {frac:.0%} of frames with a pose "
        f"({'≥' if ok else '<'} {o.min_fully_visible_fraction:.0%} required)"
    )
    if not ok:
        reason += f"; least visible: {worst}"
    return CheckResult("fully_visible", ok, reason)


def _entrance_at_start(features: np.ndarray, detected: np.ndarray, o: CheckOptions) -> CheckResult:
    n = max(1, int(round(o.start_window_s * FPS)))
    head, det = features[:n], detected[:n].any(axis=1)
    if not det.any():
        return CheckResult(
            "entrance_at_start", True, f"nobody visible in the first {o.start_window_s:g} s"
        )
    d = float(np.median(distance_m(head[det])))
    ok = d >= o.entrance_min_m
    return CheckResult(
        "entrance_at_start",
        ok,
        f"user at about {d:.1f} m in the first {o.start_window_s:g} s "
        f"({'≥' if ok else '<'} {o.entrance_min_m:g} m entrance distance)",
    )


def run_checks(
    features: np.ndarray, detected: np.ndarray, n_people: np.ndarray, options: CheckOptions
) -> list[CheckResult]:
    """Run the enabled checks on one extracted video (10 fps frames).

    Parameters
    ----------
    features : ndarray (N, N_FEATURES)
    detected : ndarray (N, len(PARTS)), bool
    n_people : ndarray (N,), int
        People seen in each frame by any detector (``VideoExtraction.n_seen``).
    options : CheckOptions

    Returns
    -------
    list of CheckResult, in ``options.enabled`` order
    """
    return run_checks_on([(features, detected)], n_people, options)


def run_checks_on(
    chunks: Iterable[tuple[np.ndarray, np.ndarray]], n_people: np.ndarray, options: CheckOptions
) -> list[CheckResult]:
    """:func:`run_checks` on a video's (features, detected) in consecutive pieces.

    Keeps a few bytes per frame, not the rows: a long video streamed from
    disk is checked in flat memory.
    """
    n_head = max(1, int(round(options.start_window_s * FPS)))
    visible, head, head_det = [], [], []
    seen = 0
    for features, detected in chunks:
        visible.append(_visible(features, detected, options))
        if seen < n_head:
            head.append(features[: n_head - seen])
            head_det.append(detected[: n_head - seen])
        seen += len(features)
    k = len(options.visible_landmarks)
    vis = np.concatenate(visible) if visible else np.zeros((0, k), dtype=bool)
    runners = {
        "single_user": lambda: _single_user(np.asarray(n_people), options),
        "fully_visible": lambda: _fully_visible(vis, options),
        "entrance_at_start": lambda: _entrance_at_start(
            np.concatenate(head), np.concatenate(head_det), options
        ),
    }
    return [runners[name]() for name in options.enabled]
