"""The real-time loop: source -> presence/features -> station -> robot, back-end, sinks.

Deadline-based at 10 fps (LeRobot's pattern): frame ``k`` is due at
``start + k / fps``; the loop sleeps until the deadline, and an iteration
that overruns its period is counted and logged, and the deadlines it missed
are skipped (the camera thread keeps only the newest frame: a slow frame is
dropped, never queued). A file run as fast as possible takes every frame of
the 10 fps grid and uses its media time as the clock. Timestamps are
monotonic.

The loop carries out the :class:`~sayhi.runtime.Station`'s effects. A robot
call that fails (:class:`~sayhi.errors.RobotError`) marks the robot down:
the station gets a ``disconnected`` event (it stops issuing speech: the safe
state) and the loop reconnects every ``robot_retry_s`` until it answers.
"""

from __future__ import annotations

import datetime as dt
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from sayhi.errors import RobotError, SayhiError
from sayhi.runtime._latency import StageTimes
from sayhi.runtime._machine import BackendCall, Record, RobotCall, Station, Tick
from sayhi.runtime._robot import RobotEvent
from sayhi.schema import FPS

__all__ = ["Clock", "LiveLoop", "RunOptions", "RunSummary"]


class Clock:
    """The loop's clock: monotonic seconds since start, or the media time of a file."""

    def __init__(self, media: bool):
        self.media = media
        self.t = 0.0
        self._t0 = time.monotonic()

    def start(self) -> None:
        self._t0 = time.monotonic()

    def __call__(self) -> float:
        return self.t if self.media else time.monotonic() - self._t0


@dataclass(frozen=True)
class RunOptions:
    """Knobs of the loop.

    Parameters
    ----------
    fps : float
        Frame rate of the loop (the schema's 10).
    robot_retry_s : float
        Seconds between reconnection attempts to a robot that is down.
    latency_every_s : float
        Seconds between ``latency`` records in a session.
    max_frames : int, optional
        Stop after this many frames (benchmarks, tests).
    sync_timeout_s : float
        A file run as fast as possible waits up to this long (wall clock) for
        an outstanding back-end answer before the next frame, as if the
        back-end answered within a frame, as it does in real time.
    """

    fps: float = FPS
    robot_retry_s: float = 2.0
    latency_every_s: float = 1.0
    max_frames: int | None = None
    sync_timeout_s: float = 15.0


@dataclass
class RunSummary:
    """What a run did."""

    frames: int = 0
    overruns: int = 0
    dropped: int = 0
    sessions: list = field(default_factory=list)  # (session_id, end reason)
    stages: dict = field(default_factory=dict)
    ended_by: str = "input ended"


class LiveLoop:
    """Runs a :class:`Station` on a source with a robot (see the module docstring).

    Parameters
    ----------
    source
        ``start()``, ``read() -> Frame | None`` (None: ended), ``close()``, ``realtime``.
    station : Station
    robot : Robot
    backend
        :class:`~sayhi.runtime.backend.HttpBackend` or ``LocalBackend``.
    features : callable
        ``Frame -> (row, anybody detected)``: only called in a session.
    presence : callable or None
        ``(rgb, t) -> bool`` for frames with an image outside a session
        (replays carry their own detections).
    log : SessionLog
        The local log (always; records only in sessions).
    sinks : list of callables
        More ``Record`` consumers (a live view): ``loop.sinks.append(view)``.
    clock : Clock
    notice : callable
        Lines for the operator (nothing about a person).
    """

    def __init__(self, source, station: Station, robot, backend, *, features, presence, log,
                 sinks=(), clock: Clock | None = None, options: RunOptions = RunOptions(),
                 notice: Callable[[str], None] = print):  # fmt: skip
        self.source, self.station, self.robot, self.backend = source, station, robot, backend
        self.features, self.presence, self.log = features, presence, log
        self.sinks = list(sinks)
        self.clock = clock or Clock(media=not source.realtime)
        self.options = options
        self.notice = notice
        self.times = StageTimes()
        self.summary = RunSummary()
        self._robot_down_since: float | None = None
        self._pending_events: list[RobotEvent] = []
        self._last_latency = 0.0
        self._overruns_reported = 0
        self._robot_s = self._poll_s = 0.0

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        """Run until the input ends (or ``max_frames``); always leaves the robot safe."""
        self._connect_robot()
        self.source.start()
        self.clock.start()
        period = 1.0 / self.options.fps
        start, k = time.monotonic(), 0
        try:
            while self.options.max_frames is None or self.summary.frames < self.options.max_frames:
                if self.source.realtime:
                    k = self._wait(start, k, period)
                if not self._one_frame():
                    break
        except KeyboardInterrupt:
            self.summary.ended_by = "interrupted"
            raise
        except SayhiError as exc:
            self.summary.ended_by = str(exc)
            raise
        finally:
            self._shutdown()
        return self.summary

    def _wait(self, start: float, k: int, period: float) -> int:
        deadline = start + k * period
        now = time.monotonic()
        if now < deadline:
            time.sleep(deadline - now)
        elif now - deadline > period:
            missed = int((now - deadline) / period)
            self.summary.overruns += 1
            self.summary.dropped += missed
            k += missed
        return k + 1

    def _one_frame(self) -> bool:
        t0 = time.perf_counter()
        frame = self.source.read()
        t1 = time.perf_counter()
        if frame is None:
            return False
        self.clock.t = frame.t
        now = self.clock()
        features, present, detector, t2 = self._observe(frame)
        events = self._robot_events(now)
        self._poll_s = time.perf_counter() - t2
        tick = Tick(
            now,
            dt.datetime.now(dt.UTC),
            present,
            features,
            tuple(events),
            tuple(self.backend.replies()),
            detector,
        )
        t3 = time.perf_counter()
        effects = self.station.step(tick)
        t4 = time.perf_counter()
        self._robot_s = 0.0
        self._carry_out(effects, features, frame)
        t5 = time.perf_counter()
        if not self.source.realtime and self.station.waiting_on_backend:
            self.backend.wait(self.options.sync_timeout_s)
        self.summary.frames += 1
        robot = self._robot_s + self._poll_s
        for stage, ms in (("capture", t1 - t0), ("extract", t2 - t1), ("policy", t4 - t3),
                          ("robot", robot), ("record", t5 - t4 - self._robot_s),
                          ("total", t5 - t0)):  # fmt: skip
            self.times.add(stage, ms * 1000.0)
        self._maybe_latency(now)
        return True

    def _observe(self, frame):
        if self.station.needs_features:
            row, present = self.features(frame)
            return row, present, "features", time.perf_counter()
        if frame.rgb is None:
            return None, bool(frame.detected.any()), "replay", time.perf_counter()
        present = self.presence(frame.rgb, frame.t)
        name = getattr(self.presence, "last", getattr(self.presence, "name", "presence"))
        return None, present, name, time.perf_counter()

    # -------------------------------------------------------------- effects
    def _carry_out(self, effects: list, features, frame) -> None:
        for effect in effects:
            if isinstance(effect, RobotCall):
                self._call_robot(effect)
            elif isinstance(effect, BackendCall):
                self.backend.call(effect)
            elif isinstance(effect, Record):
                self._record(effect, features, frame)

    def _record(self, record: Record, features, frame) -> None:
        self.log(record)
        sid = record.session_id
        if sid is not None:
            if record.type == "timing_decision":
                self.log.frame(sid, features, frame.rgb)
            ended = record.type == "session_end"
            if ended:
                self.log.close_session(sid)
                self.summary.sessions.append(self.station.ended[-1])
            self.backend.notify(sid, live=not ended)
        for sink in self.sinks:
            sink(record)

    def _maybe_latency(self, now: float) -> None:
        sid = self.station.session_id
        if sid is None or now - self._last_latency < self.options.latency_every_s:
            return
        self._last_latency = now
        window = self.times.take_window()
        rec = Record("latency", {"t": self.station.session_time(now),
                                 "n_frames": window.get("total", {}).get("n", 0),
                                 "overruns": self.summary.overruns,
                                 "stages": {k: {"median_ms": v["median_ms"], "p99_ms": v["p99_ms"]}
                                            for k, v in window.items()}}, sid)  # fmt: skip
        self._record(rec, None, None)
        if self.summary.overruns > self._overruns_reported:
            self.notice(f"{self.summary.overruns} overrun(s) so far, {self.summary.dropped} "
                        "frame(s) dropped")  # fmt: skip
            self._overruns_reported = self.summary.overruns

    # ---------------------------------------------------------------- robot
    def _connect_robot(self) -> None:
        try:
            self.robot.connect()
        except RobotError as exc:
            self._robot_lost(exc)

    def _robot_lost(self, exc: Exception, *, tell_station: bool = True) -> None:
        if self._robot_down_since is None:
            self.notice(f"robot unreachable ({exc}); staying idle and retrying every "
                        f"{self.options.robot_retry_s:g} s")  # fmt: skip
            if tell_station:
                self._pending_events.append(RobotEvent("disconnected", str(exc)))
        self._robot_down_since = time.monotonic()

    def _call_robot(self, call: RobotCall) -> None:
        if self._robot_down_since is not None:
            return
        t = time.perf_counter()
        try:
            getattr(self.robot, call.method)(*call.args)
        except RobotError as exc:
            self._robot_lost(exc)
        finally:
            self._robot_s += time.perf_counter() - t

    def _robot_events(self, now: float) -> list[RobotEvent]:
        events, self._pending_events = self._pending_events, []
        if self._robot_down_since is not None:
            if time.monotonic() - self._robot_down_since >= self.options.robot_retry_s:
                try:
                    self.robot.connect()
                    self._robot_down_since = None
                    self.notice("robot reachable again")
                    events.append(RobotEvent("connected"))
                except RobotError:
                    self._robot_down_since = time.monotonic()
            return events
        try:
            polled = self.robot.poll()
        except RobotError as exc:
            self._robot_lost(exc)
            events, self._pending_events = events + self._pending_events, []
            return events
        for e in polled:
            if e.kind == "disconnected":
                self._robot_lost(RobotError(e.text or "connection dropped"), tell_station=False)
        return events + polled

    # ------------------------------------------------------------- shutdown
    def _shutdown(self) -> None:
        t = self.clock()
        try:
            effects = self.station.finish(t, dt.datetime.now(dt.UTC), "person_lost")
            self._carry_out(effects, None, None)
        finally:
            self.summary.stages = self.times.totals()
            closers = [
                self.source.close,
                self.log.close,
                self.robot.close,
                self.features.close,
                self.backend.close,
            ]
            if self.presence is not None:
                closers.append(self.presence.close)
            for closer in closers:
                try:
                    closer()
                except Exception as exc:  # closing must not hide why the run ended
                    self.notice(f"while closing: {exc}")
