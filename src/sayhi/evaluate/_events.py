"""Event-level metrics: what a visitor experiences, per interaction (pure).

Frame accuracy hides what matters at the robot: the robot acts on its
decisions. The actions given here are what the robot did per frame: either a
policy's decisions under the paper's assumption (the robot greets at its
first ``speak`` decision and listens while the decision is ``listen``), or
what the station did with them (``sayhi.timing.conducted_states``: listening
is kept once started, a greeting stays). Then, per interaction:

- **user opens**: was the robot in ``listen`` at the frame of the user's first
  utterance without having greeted before it (*ready*), and for how long
  before it (*lead*, seconds of the ``listen`` run ending there)? Did it greet
  before the user spoke (*collision*: the robot talks over the visitor's
  opening)? A collision is never ready.
- **robot opens**: when did it greet, relative to the first frame labelled
  ``speak`` (*delay*, seconds; negative = greeted while the visitor was still
  far, *premature*)? Did it never greet (*missed*)? Summaries count a missed
  greeting as a delay of *never*: never greeting cannot improve a delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.schema import FPS

__all__ = ["InteractionEvents", "EventSummary", "delays_counting_missed", "interaction_events",
           "summarise_events"]  # fmt: skip


@dataclass(frozen=True)
class InteractionEvents:
    """What one visitor experienced (seconds from the interaction's first frame)."""

    interaction_id: str
    opener: str
    ready: bool | None = None
    lead_s: float | None = None
    collision: bool | None = None
    greet_s: float | None = None
    delay_s: float | None = None
    missed: bool | None = None
    utterance_s: float | None = None
    listen_s: float | None = None

    def to_json(self) -> dict:
        return dict(self.__dict__)


def interaction_events(
    interaction_id: str,
    opener: str,
    actions,
    labels,
    utterance_frame: int | None,
) -> InteractionEvents:
    """Events of one interaction from its decided actions and true labels (str arrays)."""
    actions = np.asarray(actions, dtype=object)
    labels = np.asarray(labels, dtype=object)
    speak = np.flatnonzero(actions == "speak")
    first_greet = int(speak[0]) if len(speak) else None
    greet_s = None if first_greet is None else first_greet / FPS
    if opener == "user":
        u = len(actions) - 1 if utterance_frame is None else int(utterance_frame)
        u = min(u, len(actions) - 1)
        collision = first_greet is not None and first_greet < u
        ready = actions[u] == "listen" and not collision
        k = u
        while ready and k >= 0 and actions[k] == "listen":
            k -= 1
        return InteractionEvents(interaction_id, opener, ready=bool(ready),
                                 lead_s=(u - k) / FPS if ready else 0.0,
                                 collision=bool(collision), greet_s=greet_s,
                                 utterance_s=u / FPS,
                                 listen_s=(k + 1) / FPS if ready else None)  # fmt: skip
    true_speak = np.flatnonzero(labels == "speak")
    listen = np.flatnonzero(actions[: len(actions) if first_greet is None else first_greet]
                            == "listen")  # fmt: skip
    listen_s = float(listen[0]) / FPS if len(listen) else None
    if first_greet is None:
        return InteractionEvents(interaction_id, opener, missed=True, listen_s=listen_s)
    ref = int(true_speak[0]) if len(true_speak) else len(labels)
    return InteractionEvents(
        interaction_id, opener, greet_s=greet_s,
        delay_s=(first_greet - ref) / FPS, missed=False, listen_s=listen_s,
    )  # fmt: skip


@dataclass(frozen=True)
class EventSummary:
    """Event metrics over a set of interactions."""

    n_user: int
    n_robot: int
    ready_rate: float
    median_lead_s: float
    collision_rate: float
    greeted_rate: float
    premature_rate: float
    median_delay_s: float
    p90_abs_delay_s: float
    median_greet_s: float
    median_delay_greeted_s: float
    greeted_1s_rate: float
    greeted_2s_rate: float
    greeted_4s_rate: float

    def to_json(self) -> dict:
        return {k: _json_number(v) for k, v in self.__dict__.items()}


def _json_number(v):
    """NaN (no data) -> None, +inf (a median over mostly missed greetings) -> "never"."""
    if isinstance(v, float) and np.isnan(v):
        return None
    return "never" if isinstance(v, float) and np.isinf(v) and v > 0 else v


def delays_counting_missed(events: list[InteractionEvents]) -> np.ndarray:
    """Delays (s) of the robot-opened interactions, a missed greeting as +inf (never)."""
    return np.array([np.inf if e.missed else e.delay_s for e in events if e.opener == "robot"],
                    dtype=float)  # fmt: skip


def summarise_events(events: list[InteractionEvents]) -> EventSummary:
    user = [e for e in events if e.opener == "user"]
    robot = [e for e in events if e.opener == "robot"]
    greeted = [e for e in robot if not e.missed]
    delays = np.array([e.delay_s for e in greeted], dtype=float)
    every = delays_counting_missed(robot)
    leads = np.array([e.lead_s for e in user if e.ready], dtype=float)

    def rate(xs):
        return float(np.mean(xs)) if len(xs) else float("nan")

    return EventSummary(
        n_user=len(user),
        n_robot=len(robot),
        ready_rate=rate([e.ready for e in user]),
        median_lead_s=float(np.median(leads)) if len(leads) else float("nan"),
        collision_rate=rate([e.collision for e in user]),
        greeted_rate=rate([not e.missed for e in robot]),
        premature_rate=rate([d < 0 for d in delays]) if len(delays) else float("nan"),
        median_delay_s=float(np.median(every)) if len(every) else float("nan"),
        p90_abs_delay_s=float(np.percentile(np.abs(delays), 90)) if len(delays) else float("nan"),
        median_greet_s=float(np.median([e.greet_s for e in greeted])) if greeted else float("nan"),
        median_delay_greeted_s=float(np.median(delays)) if len(delays) else float("nan"),
        greeted_1s_rate=rate(every <= 1.0),
        greeted_2s_rate=rate(every <= 2.0),
        greeted_4s_rate=rate(every <= 4.0),
    )
