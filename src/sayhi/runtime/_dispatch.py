"""The robot's own thread: every robot call of the live loop, in order, off the 10 fps loop.

The loop hands :class:`RobotWorker` its calls (``say``, ``listen``,
``attend``, ``led``, the stops) and asks once a frame for what the robot
observed (:meth:`RobotWorker.tick`, then :meth:`RobotWorker.events`); the
worker carries them out one after the other on its thread, so a robot that
takes seconds to answer (a reconnect, an ``auth`` never answered, a hanging
request) holds up the robot, never the loop.

A :class:`~sayhi.errors.RobotError` from a call, a poll or the first
``connect`` marks the robot down: a ``disconnected`` event goes to the loop
(the station stops issuing speech: the safe state), calls are dropped while
it is down, and the worker reconnects every ``retry_s`` until it answers
(then a ``connected`` event). Any other exception is a bug: it is raised on
the loop at the next :meth:`RobotWorker.events`.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable

from sayhi.errors import RobotError
from sayhi.runtime._robot import RobotEvent

__all__ = ["RobotWorker"]

_CONNECT, _SERVICE, _CLOSE = "connect", "service", "close"


class RobotWorker:
    """One thread per robot that carries out its calls in order (see the module docstring).

    Parameters
    ----------
    robot : Robot
        Touched only by the worker's thread once :meth:`start` was called.
    retry_s : float
        Seconds between reconnection attempts while the robot is down (checked
        at each :meth:`tick`).
    notice : callable
        Lines for the operator (robot down, back).
    """

    def __init__(self, robot, *, retry_s: float, notice: Callable[[str], None] = print):
        self.robot, self.retry_s, self.notice = robot, retry_s, notice
        self._cond = threading.Condition()
        self._jobs: deque = deque()
        self._events: list[RobotEvent] = []
        self._error: BaseException | None = None
        self._busy = self._service_queued = False
        self._down_since: float | None = None
        self.dropped = 0  # calls not made because the robot was down
        self._thread = threading.Thread(target=self._run, name="robot", daemon=True)

    # ------------------------------------------------------------ the loop's side
    @property
    def up(self) -> bool:
        """Whether the robot answered its last call (False while reconnecting)."""
        return self._down_since is None

    def start(self) -> None:
        """Start the thread; its first job is ``robot.connect()``."""
        self._put(_CONNECT)
        self._thread.start()

    def call(self, method: str, args: tuple = ()) -> None:
        """Queue ``robot.<method>(*args)``; returns at once."""
        self._put((method, tuple(args)))

    def tick(self) -> None:
        """Once a frame: ask for the robot's events (or a reconnection once one is due).

        At most one such request waits in the queue: a robot stuck in a call
        is asked once when it is free again, not once per frame it missed.
        """
        with self._cond:
            if not self._service_queued:
                self._service_queued = True
                self._jobs.append(_SERVICE)
                self._cond.notify_all()

    def events(self) -> list[RobotEvent]:
        """What the robot reported since the last call, oldest first; never blocks.

        Raises
        ------
        Exception
            What a robot call raised that was not a :class:`RobotError` (a bug).
        """
        with self._cond:
            if self._error is not None:
                error, self._error = self._error, None
                raise error
            out, self._events = self._events, []
        return out

    def drain(self, timeout_s: float) -> bool:
        """Wait until every queued job is done (a file run as fast as possible); False on timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._jobs or self._busy:
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():
                    return False
                self._cond.wait(left)
        return True

    def close(self, timeout_s: float) -> None:
        """Carry out what is queued, close the robot and end the thread (waits up to ``timeout_s``)."""
        if not self._thread.is_alive():
            self.robot.close()
            return
        self._put(_CLOSE)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self.notice(f"the robot did not finish its last calls within {timeout_s:g} s; "
                        "left to its thread")  # fmt: skip

    # ------------------------------------------------------------ the worker's side
    def _put(self, job) -> None:
        with self._cond:
            self._jobs.append(job)
            self._cond.notify_all()

    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._jobs:
                    self._cond.wait()
                job = self._jobs.popleft()
                self._busy = True
                if job == _SERVICE:
                    self._service_queued = False
            try:
                if job == _CLOSE:
                    self.robot.close()
                    return
                self._do(job)
            except Exception as exc:  # a bug in a robot: the loop raises it
                with self._cond:
                    self._error = exc
            finally:
                with self._cond:
                    self._busy = False
                    self._cond.notify_all()

    def _do(self, job) -> None:
        if job == _CONNECT:
            self._try(self.robot.connect)
        elif job == _SERVICE:
            self._service()
        elif self.up:
            method, args = job
            self._try(getattr(self.robot, method), *args)
        else:
            self.dropped += 1

    def _try(self, fn, *args):
        try:
            return fn(*args)
        except RobotError as exc:
            self._lost(exc)
            return None

    def _service(self) -> None:
        if not self.up:
            if time.monotonic() - self._down_since >= self.retry_s:
                self._reconnect()
            return
        polled = self._try(self.robot.poll) or []
        for event in polled:
            if event.kind == "disconnected":
                self._lost(RobotError(event.text or "connection dropped"), tell_loop=False)
        # the worker says "connected" itself, once per reconnection (the Furhat adapters
        # report their own too: the station got two)
        self._emit(*(e for e in polled if e.kind != "connected"))

    def _reconnect(self) -> None:
        try:
            self.robot.connect()
        except RobotError:
            self._down_since = time.monotonic()
            return
        self._down_since = None
        self.notice("robot reachable again")
        self._emit(RobotEvent("connected"))

    def _lost(self, exc: Exception, *, tell_loop: bool = True) -> None:
        if self._down_since is None:
            self.notice(f"robot unreachable ({exc}); staying idle and retrying every "
                        f"{self.retry_s:g} s")  # fmt: skip
            if tell_loop:
                self._emit(RobotEvent("disconnected", str(exc)))
        self._down_since = time.monotonic()

    def _emit(self, *events: RobotEvent) -> None:
        with self._cond:
            self._events.extend(events)
