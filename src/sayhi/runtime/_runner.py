"""The real-time loop: source -> presence/features -> station -> robot, back-end, sinks.

Deadline-based at 10 fps (LeRobot's pattern): frame ``k`` is due at
``start + k / fps``; the loop sleeps until the deadline, and an iteration
that overruns its period is counted and logged, and the deadlines it missed
are skipped (the camera thread keeps only the newest frame: a slow frame is
dropped, never queued). A file run as fast as possible takes every frame of
the 10 fps grid and uses its media time as the clock. Timestamps are
monotonic.

The loop carries out the :class:`~sayhi.runtime.Station`'s effects. The
robot's calls, polls and reconnections run on the robot's own thread
(:class:`~sayhi.runtime._dispatch.RobotWorker`), the back-end's on its
threads, so a real-time loop never waits on either. A robot call that fails
(:class:`~sayhi.errors.RobotError`) marks the robot down: the station gets
a ``disconnected`` event (it stops issuing speech: the safe state) and the
worker reconnects every ``robot_retry_s`` until it answers. A file run as
fast as possible waits for the robot's calls at each frame instead, as if
the robot answered within the frame: the same replay gives the same run.

Per-stage times (``latency`` records, :attr:`RunSummary.stages`, in ms):
``wait`` (a real-time source's read, waiting for the next frame; not in
``total``), ``capture`` (a file's read: decoding), ``extract`` (presence or
features), ``policy`` (the station's step), ``robot`` (handing calls to the
robot's thread; a file run as fast as possible: waiting for them),
``record`` (logs, back-end queue, sinks) and ``total`` (the frame's compute).
"""

from __future__ import annotations

import datetime as dt
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from sayhi.errors import SayhiError
from sayhi.runtime._dispatch import RobotWorker
from sayhi.runtime._latency import StageTimes
from sayhi.runtime._machine import BackendCall, Record, RobotCall, Station, Tick
from sayhi.schema import FPS

__all__ = ["Clock", "LiveLoop", "RunOptions", "RunSummary"]

_timer = time.perf_counter  # the stages' clock (a test replaces it)
_AUDIO_RATE = 16_000
#: The microphone's chunks kept in memory (about 8 s; never written before a session opens).
_HEARD_CHUNKS = 256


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
        an outstanding back-end answer, and for the robot's calls, before the
        next frame, as if they answered within a frame, as in real time.
    robot_close_s : float
        At the end, seconds the robot's thread gets for its last calls (the
        safe state: stop speaking, LED off) and ``close()``.
    """

    fps: float = FPS
    robot_retry_s: float = 2.0
    latency_every_s: float = 1.0
    max_frames: int | None = None
    sync_timeout_s: float = 15.0
    robot_close_s: float = 10.0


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
    media : callable, optional
        ``media(session_id, recording, t0) -> SessionMedia | None``: a session's
        recording, opened at its start (loop time ``t0``) with what the back-end
        records then. Before the ``session_end`` record a ``recording`` record
        says the video frames it kept and dropped.
    microphone : Microphone, optional
        ``--audio``: the visitor's voice (``events(t)``), the robot's masked
        out (``mask(t, speaking)``); its threads started with the source's.

    Attributes
    ----------
    status : StatusLine or None
        Set it (``loop.status = StatusLine(sys.stderr)``) to have
        ``status.update(loop.status_fields)`` called after each frame: a
        terminal's live line.
    """

    def __init__(self, source, station: Station, robot, backend, *, features, presence, log,
                 sinks=(), clock: Clock | None = None, options: RunOptions = RunOptions(),
                 notice: Callable[[str], None] = print, microphone=None,
                 media=None):  # fmt: skip
        self.source, self.station, self.robot, self.backend = source, station, robot, backend
        self.microphone, self.open_media = microphone, media
        self._recording: dict[str, dict] = {}  # session id -> what the back-end records
        self._media = None  # the open session's SessionMedia
        self._finishing: list = []  # closed ones whose writer may still be at work
        self._heard: deque = deque(maxlen=_HEARD_CHUNKS)  # the microphone's last chunks
        self._tap_lock = threading.Lock()
        if microphone is not None and media is not None:
            microphone.taps.append(self._audio_tap)
        self.features, self.presence, self.log = features, presence, log
        self.sinks = list(sinks)
        self.clock = clock or Clock(media=not source.realtime)
        self.options = options
        self.notice = notice
        self.times = StageTimes()
        self.summary = RunSummary()
        self.status = None
        self._worker: RobotWorker | None = None
        self._last_latency = 0.0
        self._overruns_reported = 0
        self._robot_s = 0.0

    @property
    def robot_up(self) -> bool:
        """Whether the robot answered its last call (False while it is down)."""
        return self._worker is not None and self._worker.up

    def status_fields(self) -> dict:
        """What the live status line shows (nothing about a person)."""
        return {"state": self.station.state, "sessions": len(self.summary.sessions),
                "frames": self.summary.frames, "dropped": self.summary.dropped,
                "p99_ms": self.times.recent_p99("total"), "robot_up": self.robot_up,
                "t": None if self.source.realtime else self.clock.t}  # fmt: skip

    # ------------------------------------------------------------------ run
    def run(self) -> RunSummary:
        """Run until the input ends (or ``max_frames``); always leaves the robot safe."""
        self._worker = RobotWorker(self.robot, retry_s=self.options.robot_retry_s,
                                   notice=self.notice)  # fmt: skip
        self._worker.start()
        self.source.start()
        if self.microphone is not None:
            self.microphone.start()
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
        t0 = _timer()
        frame = self.source.read()
        t1 = _timer()
        if frame is None:
            return False
        self.clock.t = frame.t
        now = self.clock()
        self._robot_s = 0.0
        self._on_robot(self._worker.tick)
        self._sync_robot()
        features, present, detector = self._observe(frame)
        events = self._on_robot(self._worker.events)
        if self.microphone is not None:  # the visitor's voice: as the robot's user_speaking
            events = [*events, *self.microphone.events(now)]
            features = self.microphone.with_voice(features, now)  # and the row's audio part
        replies = tuple(self.backend.replies())
        for reply in replies:  # the back-end's recording switch, asked at the session's start
            if reply.op == "start_session" and reply.ok:
                self._recording[reply.data["session_id"]] = reply.data.get("recording")
        tick = Tick(now, dt.datetime.now(dt.UTC), present, features, tuple(events), replies,
                    detector)  # fmt: skip
        t2, before = _timer(), self._robot_s
        effects = self.station.step(tick)
        t3 = _timer()
        self._carry_out(effects, features, frame)
        if self.microphone is not None:  # the robot's own voice is not the visitor's
            self.microphone.mask(now, self.station.robot_speaking)
        self._sync_robot()
        t4 = _timer()
        if not self.source.realtime and self.station.waiting_on_backend:
            self.backend.wait(self.options.sync_timeout_s)
        self.summary.frames += 1
        self._add_times((t0, t1, t2, t3, t4), before)
        self._maybe_latency(now)
        if self.status is not None:
            self.status.update(self.status_fields)
        return True

    def _add_times(self, marks: tuple, robot_before: float) -> None:
        """Per stage, in ms. A real-time source's read waits for the next frame: that is
        ``wait``, left out of ``total`` (a file's read decodes the frame: ``capture``)."""
        t0, t1, t2, t3, t4 = marks
        robot_after = self._robot_s - robot_before
        read, start = ("wait", t1) if self.source.realtime else ("capture", t0)
        for stage, s in ((read, t1 - t0), ("extract", t2 - t1 - robot_before),
                         ("policy", t3 - t2), ("robot", self._robot_s),
                         ("record", t4 - t3 - robot_after), ("total", t4 - start)):  # fmt: skip
            self.times.add(stage, s * 1000.0)

    def _on_robot(self, fn, *args):
        """``fn(*args)`` of the robot worker, its time counted as the ``robot`` stage."""
        t = _timer()
        try:
            return fn(*args)
        finally:
            self._robot_s += _timer() - t

    def _sync_robot(self) -> None:
        """A file run as fast as possible waits for the robot's calls to be done, as if the
        robot answered within the frame (as in real time); a real-time run never waits."""
        if not self.source.realtime:
            self._on_robot(self._worker.drain, self.options.sync_timeout_s)

    def _observe(self, frame):
        row, present, name = self._observe_decision(frame)
        if not present:  # the other cameras' detectors ran on their own threads
            seen = next((v.name for v in frame.others if v.present), None)
            if seen is not None:
                return row, True, f"{name}@{seen}"
        return row, present, name

    def _observe_decision(self, frame):
        if self.station.needs_features:
            row, present = self.features(frame)
            return row, present, "features"
        if frame.rgb is None:
            return None, bool(frame.detected.any()), "replay"
        present = self.presence(frame.rgb, frame.t)
        return None, present, getattr(self.presence, "last", getattr(self.presence, "name",
                                                                     "presence"))  # fmt: skip

    # -------------------------------------------------------------- effects
    def _carry_out(self, effects: list, features, frame) -> None:
        for effect in effects:
            if isinstance(effect, RobotCall):
                self._on_robot(self._worker.call, effect.method, effect.args)
            elif isinstance(effect, BackendCall):
                self.backend.call(effect)
            elif isinstance(effect, Record):
                self._record(effect, features, frame)

    def _record(self, record: Record, features, frame) -> None:
        if record.type == "session_end" and self._media is not None:  # before the last record
            self._record(Record("recording", {"t": record.data.get("t"),
                                              **self._media.summary()}, record.session_id),
                         None, None)  # fmt: skip
        self.log(record)
        sid = record.session_id
        if sid is not None:
            if record.type == "session_start" and self.open_media is not None:
                self._open_media(sid, frame)
            if record.type == "timing_decision":
                self.log.frame(sid, features)
                if self._media is not None:
                    self._media.frame(frame, features)
            ended = record.type == "session_end"
            if ended:
                self.log.close_session(sid)
                self._close_media(self.clock.t + 1.0 / self.options.fps)  # its frame's end
                self.summary.sessions.append(self.station.ended[-1])
            self.backend.notify(sid, live=not ended)
        for sink in self.sinks:
            sink(record)

    def _open_media(self, sid: str, frame) -> None:
        """The session's recording, from its first frame's time; the microphone's chunks
        of that time already heard go in first (a file in step is read ahead of the loop)."""
        t0 = frame.t if frame is not None else self.clock()
        with self._tap_lock:
            self._media = self.open_media(sid, self._recording.pop(sid, None), t0)
            if self._media is not None:
                for t, chunk in self._heard:
                    if t + len(chunk) / _AUDIO_RATE > t0:
                        self._media.audio(t, chunk)

    def _audio_tap(self, t: float, chunk) -> None:
        """A microphone chunk (on the audio reader's thread): to the open recording and to
        a closed one still waiting for its last audio."""
        with self._tap_lock:
            self._heard.append((t, chunk))
            for media in (self._media, *self._finishing):
                if media is not None and media.wants_audio():
                    media.audio(t, chunk)

    def _close_media(self, t_end: float) -> None:
        with self._tap_lock:
            media, self._media = self._media, None
            if media is not None:
                media.close(t_end)  # its writer finishes and hands the files to the back-end
                self._finishing = [m for m in self._finishing if m.finishing] + [media]

    def _join_media(self) -> None:
        for media in self._finishing:  # at the end: the files complete before the upload
            media.join(self.options.robot_close_s)

    def _maybe_latency(self, now: float) -> None:
        if now - self._last_latency < self.options.latency_every_s:
            return
        self._last_latency = now
        window = self.times.take_window()  # also outside a session: the window stays short
        if self.summary.overruns > self._overruns_reported:
            self.notice(f"{self.summary.overruns} overrun(s) so far, {self.summary.dropped} "
                        "frame(s) dropped")  # fmt: skip
            self._overruns_reported = self.summary.overruns
        sid = self.station.session_id
        if sid is None:
            return
        rec = Record("latency", {"t": self.station.session_time(now),
                                 "n_frames": window.get("total", {}).get("n", 0),
                                 "overruns": self.summary.overruns,
                                 "stages": {k: {"median_ms": v["median_ms"], "p99_ms": v["p99_ms"]}
                                            for k, v in window.items()}}, sid)  # fmt: skip
        self._record(rec, None, None)

    # ------------------------------------------------------------- shutdown
    def _shutdown(self) -> None:
        t = self.clock()
        try:
            effects = self.station.finish(t, dt.datetime.now(dt.UTC), "person_lost")
            self._carry_out(effects, None, None)
        finally:
            self.summary.stages = self.times.totals()
            if self.status is not None:
                self.status.close()
            closers = [
                self.source.close,
                self.log.close,
                self._close_robot,
                self.features.close,
                self._join_media,
                self.backend.close,
            ]
            if self.presence is not None:
                closers.append(self.presence.close)
            if self.microphone is not None:
                closers.append(self.microphone.close)
            for closer in closers:
                try:
                    closer()
                except Exception as exc:  # closing must not hide why the run ended
                    self.notice(f"while closing: {exc}")

    def _close_robot(self) -> None:
        self._worker.close(self.options.robot_close_s)
