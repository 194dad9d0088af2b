"""What the station does with a policy's decisions until someone opens (pure).

A policy decides ``wait`` / ``speak`` / ``listen`` per frame. The station
(``sayhi run``) acts on those decisions with a few rules of its own, and
:class:`Conduct` is those rules, as one object both use: the station steps
it live, ``sayhi evaluate`` (its station protocol, the default) steps it over
each recorded interaction, so what is scored is what the robot does.

- The first ``listen`` starts listening, and the robot keeps listening (a
  commit: later ``wait`` frames do not stop it).
- The first ``speak`` greets (also while listening).
- A policy that does not decide the greeting itself (``decides_greeting``
  False: the paper's pipeline) is greeted for after ``listen_timeout_s`` of
  listening in which the visitor did not speak.
- Never over a visitor who is talking, and never at a frame in which nobody
  is in view (the visitor may have left: a greeting then reaches no one).
- A visitor who starts talking makes the robot listen (the rest of their
  words are caught).

The station also opens a session only a few frames after a visitor is seen
(:func:`session_start_frame`) and ends it after ``lost_after_s`` without
anyone in view; :func:`conducted_states` models both for the evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.schema import FPS
from sayhi.timing._smoothing import Smoothing

__all__ = [
    "LIVE_SMOOTHING", "SESSION_LAG_FRAMES", "Conduct", "ConductOptions", "conducted_states",
    "session_start_frame",
]  # fmt: skip

#: The smoothing the live station gives the paper's pipeline (a window
#: policy's own commit rule decides). It goes inside the policy
#: (``load_policy``), so the station protocol of ``sayhi evaluate`` uses it too.
LIVE_SMOOTHING = Smoothing(min_dwell=8)

#: Frames from the one that confirms a visitor to the session's first decision:
#: the ``start_session`` answer is read at the next frame (a back-end that
#: answers within a frame, as ``--consent always`` does), and that frame's
#: features were taken before the session existed, so the policy starts at the
#: frame after.
SESSION_LAG_FRAMES = 2


@dataclass(frozen=True)
class ConductOptions:
    """The station's rules around a policy (times in seconds).

    Parameters
    ----------
    listen_timeout_s : float
        Greet after listening this long without the visitor speaking; only for
        a policy that does not decide the greeting itself.
    confirm_frames : int
        Consecutive frames with a person before a session is opened.
    lost_after_s : float
        Seconds with nobody in view that end a session.
    """

    listen_timeout_s: float = 6.0
    confirm_frames: int = 3
    lost_after_s: float = 3.0

    def __post_init__(self):
        for name in ("listen_timeout_s", "lost_after_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}")
        if int(self.confirm_frames) < 1:
            raise ConfigError(f"confirm_frames must be at least 1, got {self.confirm_frames}")


class Conduct:
    """The station's rules for one session (see the module docstring).

    Parameters
    ----------
    listen_timeout_s : float

    Attributes
    ----------
    phase : {"timing", "listening", "open"}
        ``open``: someone opened (the robot greeted, or the visitor spoke).
    listen_t, greet_t : float or None
        When the robot started listening / greeted (the caller's clock).
    why : str or None
        Why the last move was made: ``policy``, ``listen_timeout``, ``user_speaking``.
    """

    def __init__(self, listen_timeout_s: float = 6.0):
        self.listen_timeout_s = listen_timeout_s
        self.reset()

    def reset(self, decides_greeting: bool = False) -> None:
        """A new session; ``decides_greeting``: the policy's own deadline greets."""
        self.decides_greeting = bool(decides_greeting)
        self.phase = "timing"
        self.listen_t: float | None = None
        self.greet_t: float | None = None
        self.why: str | None = None

    def step(self, t: float, action: str, *, present: bool, user_talking: bool) -> str | None:
        """One decision at time ``t``; returns ``"listen"`` or ``"greet"`` when the robot
        starts doing that now (``why`` says why), else None."""
        if self.phase == "open":
            return None
        can_greet = present and not user_talking
        if action == "speak" and can_greet:
            return self._greet(t, "policy")
        if self.phase == "timing" and action == "listen":
            return self._listen(t, "policy")
        return self.tick(t, present=present, user_talking=user_talking)

    def tick(self, t: float, *, present: bool, user_talking: bool) -> str | None:
        """A frame without a decision: only the listen timeout can act."""
        timed_out = (self.phase == "listening" and not self.decides_greeting
                     and t - self.listen_t >= self.listen_timeout_s - 1e-9)  # fmt: skip
        if timed_out and present and not user_talking:
            return self._greet(t, "listen_timeout")
        return None

    def user_started(self, t: float) -> str | None:
        """The visitor started talking: listen, if not yet (``"listen"``)."""
        return self._listen(t, "user_speaking") if self.phase == "timing" else None

    def opened(self) -> None:
        """Someone opened the conversation: the rules are done."""
        self.phase = "open"

    def _listen(self, t: float, why: str) -> str:
        self.phase, self.listen_t, self.why = "listening", t, why
        return "listen"

    def _greet(self, t: float, why: str) -> str:
        self.phase, self.greet_t, self.why = "open", t, why
        return "greet"


def session_start_frame(present: np.ndarray, confirm_frames: int = 3) -> int | None:
    """Frame of a session's first decision for an interaction seen from frame 0.

    The first run of ``confirm_frames`` frames with someone in view confirms
    the visitor; the policy starts :data:`SESSION_LAG_FRAMES` later. None: no
    session (nobody confirmed, or too late to decide anything).
    """
    run = 0
    for k, p in enumerate(np.asarray(present, dtype=bool)):
        run = run + 1 if p else 0
        if run >= confirm_frames:
            start = k + SESSION_LAG_FRAMES
            return start if start < len(present) else None
    return None


def conducted_states(actions, present, *, decides_greeting: bool, utterance_frame: int | None,
                     options: ConductOptions = ConductOptions(),
                     start: int | None = None) -> np.ndarray:  # fmt: skip
    """What the robot does at each frame of one interaction, as the station would.

    Parameters
    ----------
    actions : array of str (N,)
        The policy's decisions for frames ``start..N-1`` of the interaction
        (it is reset at the session's first frame), placed at those frames;
        entries before ``start`` are ignored.
    present : array of bool (N,)
        Someone in view, per frame (the replay's detection flags).
    decides_greeting : bool
    utterance_frame : int or None
        The visitor's first word (they talk from then on), None: never.
    start : int, optional
        The session's first decision frame; default :func:`session_start_frame`.

    Returns
    -------
    ndarray of str (N,)
        ``wait`` (quiet, not listening), ``listen`` (listening), ``speak``
        (greeted at or before this frame). Frames before the session and
        after it ended (``lost_after_s`` with nobody in view) are ``wait``
        unless the robot had greeted.
    """
    present = np.asarray(present, dtype=bool)
    n = len(present)
    states = np.full(n, "wait", dtype=object)
    start = session_start_frame(present, options.confirm_frames) if start is None else start
    if start is None:
        return states
    conduct = Conduct(options.listen_timeout_s)
    conduct.reset(decides_greeting)
    seen = np.flatnonzero(present[:start])
    last_seen = seen[-1] / FPS if len(seen) else -np.inf
    for k in range(start, n):
        t = k / FPS
        last_seen = t if present[k] else last_seen
        if t - last_seen >= options.lost_after_s - 1e-9:
            break  # the session ended: nobody in view
        talking = utterance_frame is not None and k >= utterance_frame
        if talking and conduct.phase != "open":
            # the robot was ready only if it listened before; from the next frame on it
            # listens to the visitor who opened
            states[k] = "listen" if conduct.phase == "listening" else "wait"
            states[k + 1 :] = "listen"
            break
        conduct.step(t, str(actions[k]), present=bool(present[k]), user_talking=False)
        states[k] = {"timing": "wait", "listening": "listen", "open": "speak"}[conduct.phase]
        if conduct.phase == "open":
            states[k:] = "speak"
            break
    return states
