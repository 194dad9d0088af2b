"""A replayed visitor for the live view: what the live loop posts, from simulated data.

A stand-in for ``sayhi run --replay`` until the live loop lands: it plays a
simulated interaction frame by frame at 10 fps through a real (small) timing
policy and posts, as the loop will (docs/runtime-events.md), the presence
calls, the consent, the session, every ``timing_decision`` with its scores,
the ``commit``, the ``greeting``, the visitor's and the robot's utterances
(answered by the back-end), ``latency`` once a second and the end.

The policy: a random forest (20 trees) trained on a small simulated dataset,
with the zero-velocity forecaster, in the paper's streaming protocol
(:class:`~sayhi.timing.TimingClassifier`). It is small so that the demo
starts in seconds; its decisions are real decisions of that model on
**simulated** data, not the paper's model.
"""

from __future__ import annotations

import datetime as dt
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sayhi.schema import LABELS, POSE_SLICE

__all__ = ["DemoVisit", "demo_policy", "pose2d", "replay_visit"]

FRAME_S = 0.1


@dataclass(frozen=True)
class DemoVisit:
    """One replayed visit.

    Parameters
    ----------
    station_id : str
    speed : float
        1.0 plays at the loop's 10 fps; 10.0 ten times faster.
    skeleton : bool
        Send ``pose2d`` (the station allows the skeleton view).
    questions : tuple of (str, str)
        (language, text) the visitor asks after the greeting; the back-end answers.
    """

    station_id: str = "bonn-1"
    speed: float = 1.0
    skeleton: bool = True
    questions: tuple = (
        ("de", "Wann habt ihr heute geöffnet?"),
        ("de", "Wie hoch ist eigentlich der Kölner Dom?"),
    )


def demo_policy(seed: int = 0):
    """Train the demo's small policy; returns ``(policy, replayable interactions)``.

    The interactions are the simulated dataset's test split (not trained on).
    """
    from sayhi.models import ActionScorer, make_action_classifier
    from sayhi.models.forecast import ZeroVelocityForecaster
    from sayhi.simulate import SimulationOptions, simulate
    from sayhi.timing import Smoothing, TimingClassifier

    interactions = list(simulate(SimulationOptions(n_interactions=10, n_test=4, seed=seed)))
    train = [i for i in interactions if i.meta["split"] == "train"]
    X = np.concatenate([i.features for i in train])
    y = np.concatenate([i.labels for i in train])
    model = make_action_classifier("rf", n_estimators=20, random_state=seed).fit(X, y)
    forecaster = ZeroVelocityForecaster().fit([i.features for i in train])
    policy = TimingClassifier(forecaster, ActionScorer(model), Smoothing(min_dwell=3))
    return policy, [i for i in interactions if i.meta["split"] == "test"]


def pose2d(features: np.ndarray) -> list[list[float]]:
    """The 33 pose landmarks' image ``[x, y]`` of one feature row (0, 0 where not seen)."""
    pose = np.asarray(features[POSE_SLICE], dtype=float).reshape(33, 4)[:, :2]
    return np.round(pose, 3).tolist()


def _stats(ms: list[float]) -> dict:
    ms = sorted(ms)
    return {"median_ms": round(statistics.median(ms), 2),
            "p99_ms": round(ms[min(len(ms) - 1, int(0.99 * len(ms)))], 2)}  # fmt: skip


def replay_visit(
    client,
    interaction,
    policy,
    visit: DemoVisit = DemoVisit(),
    sleep: Callable[[float], None] = time.sleep,
) -> str:
    """Play one visit against a back-end; returns the session id.

    Parameters
    ----------
    client
        An ``httpx.Client`` (or FastAPI ``TestClient``) on the back-end, with the
        robot key in its headers.
    interaction : sayhi.data.Interaction
        The simulated visitor (features at 10 fps, ``meta["utterance_s"]``).
    policy : sayhi.timing.Policy
    visit : DemoVisit
    sleep : callable
        Waits (seconds); deadline-based, so posting time does not slow the clock.
    """
    replay = _Replay(client, visit, sleep)
    replay.arrive()
    replay.frames(interaction, policy)
    replay.leave()
    return replay.sid


class _Replay:
    """One visit's calls, in the loop's order; times on the visit's own clock."""

    def __init__(self, client, visit: DemoVisit, sleep: Callable[[float], None]):
        self.client, self.visit, self.sleep = client, visit, sleep
        self.station = visit.station_id
        self.tick = FRAME_S / visit.speed
        self.sid = ""
        self.t0 = dt.datetime.now(dt.UTC)
        self.t = 0.0
        self.n_said = 0

    def post(self, path: str, body: dict) -> dict:
        response = self.client.post(path, json=body)
        response.raise_for_status()
        return response.json()

    def at(self, t: float) -> str:
        # t0 + t: a faster replay keeps its own timeline.
        return (self.t0 + dt.timedelta(seconds=t)).isoformat()

    def event(self, type_: str, data: dict) -> None:
        body = {"type": type_, "data": data, "at": self.at(data.get("t", self.t))}
        self.post(f"/sessions/{self.sid}/events", body)

    def say(self, speaker: str, text: str, language: str = "de") -> dict:
        self.n_said += 1
        if speaker == "user":
            self.event("heard", {"t": self.t, "language": language, "confidence": 0.9})
        return self.post(f"/sessions/{self.sid}/utterances",
                         {"speaker": speaker, "text": text, "language": language,
                          "at": self.at(self.t), "client_ref": f"demo-{self.n_said}"})  # fmt: skip

    def greet(self, opener: str, text: str) -> None:
        self.event("greeting", {"text": text, "type": "hello", "language": "de",
                                "opener": opener, "t": self.t})  # fmt: skip

    def arrive(self) -> None:
        """Someone arrives without consent (reminded, nothing stored), presses the buzzer."""
        self.post("/presence", {"station_id": self.station, "present": True})
        self.sleep(10 * self.tick)
        self.post("/consent", {"station_id": self.station})
        self.post("/presence", {"station_id": self.station, "present": True})
        self.sid = self.post("/sessions", {"station_id": self.station})["session_id"]
        self.t0 = dt.datetime.now(dt.UTC)
        self.event("state", {"state": "in_session", "station_id": self.station})
        self.event("presence", {"present": True, "t": 0.0, "detector": "replay"})

    def frames(self, interaction, policy) -> None:
        """Every frame at 10 fps (times speed): decide, post, commit, greet; latency each second."""
        policy.reset()
        user_speaks_at = interaction.meta.get("utterance_s")
        committed, greeted = None, False
        step_ms, post_ms, overruns = [], [], 0
        start = time.perf_counter()
        for frame, row in enumerate(interaction.features):
            self.t = round(frame * FRAME_S, 3)
            began = time.perf_counter()
            decision = policy.step(row)
            step_ms.append((time.perf_counter() - began) * 1000)
            sent = time.perf_counter()
            self.event("timing_decision", self._decision(frame, row, decision))
            if committed is None and decision.action in ("listen", "speak"):
                committed = "greet" if decision.action == "speak" else "listen"
                self.event("commit", {"action": committed, "frame": frame, "t": self.t})
                if committed == "greet":
                    text = "Hallo! Ich bin Mira. Kann ich Ihnen helfen?"
                    self.greet("robot", text)
                    self.say("robot", text)
                    greeted = True
            if not greeted and user_speaks_at is not None and self.t >= user_speaks_at:
                self.greet("user", self.say("user", "Hallo!")["answer"]["text"])
                greeted = True
            post_ms.append((time.perf_counter() - sent) * 1000)
            if frame % 10 == 9:
                self.event("latency", {"t": self.t, "n_frames": frame + 1, "overruns": overruns,
                                       "stages": {"policy": _stats(step_ms[-10:]),
                                                  "post": _stats(post_ms[-10:])}})  # fmt: skip
            late = time.perf_counter() - (start + (frame + 1) * self.tick)
            if late > 0:
                overruns += 1
            else:
                self.sleep(-late)
        self.t = round(len(interaction.features) * FRAME_S, 3)

    def _decision(self, frame: int, row: np.ndarray, decision) -> dict:
        scores = dict(zip(LABELS, (round(float(v), 4) for v in decision.scores), strict=True))
        data = {"frame": frame, "t": self.t, "action": decision.action, "scores": scores,
                "forecasted": bool(decision.forecasted)}  # fmt: skip
        if self.visit.skeleton:
            data["pose2d"] = pose2d(row)
        return data

    def leave(self) -> None:
        """The visitor's questions (answered by the back-end), then they leave."""
        for language, text in self.visit.questions:
            self.say("user", text, language)
            self.sleep(10 * self.tick)
            self.t = round(self.t + 1.0, 3)
        self.event("presence", {"present": False, "t": self.t, "detector": "replay"})
        self.event("session_end", {"reason": "user_left", "t": self.t})
        self.post(f"/sessions/{self.sid}/end", {"reason": "user_left"})
        self.post("/presence", {"station_id": self.station, "present": False})
