"""The one robot interface of the live loop, and how a robot URL is opened.

Built in: a console robot (prints what it would say, reads the visitor's
words from standard input or a script file), the Furhat Remote API (REST,
port 54321), the Furhat Realtime API (WebSocket) and rosbridge; other
packages add kinds by entry point (:mod:`sayhi.runtime._registry`). The loop talks to
a robot only through :class:`Robot`; every call returns at once (the robot
says and listens asynchronously) and what the robot observes comes back as
:class:`RobotEvent` from :meth:`Robot.poll`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from sayhi.errors import ConfigError

__all__ = ["Robot", "RobotEvent", "open_robot"]

#: Event kinds a robot reports through :meth:`Robot.poll`.
EVENT_KINDS = (
    "heard",  # the visitor's words (ASR result): text, language, confidence
    "user_speaking",  # the visitor started talking (before the words are known)
    "user_silent",  # the visitor stopped talking, or a listen ended without words: text says how
    "speech_done",  # the robot finished (or stopped) saying something: text
    "say_failed",  # the robot did not say it (refused, unanswered, link dropped): text, reason
    "disconnected",  # the connection dropped: text says why
    "connected",  # connect() succeeded after the link was down (once per reconnection)
)


@dataclass(frozen=True)
class RobotEvent:
    """Something the robot observed.

    Attributes
    ----------
    kind : str
        One of ``EVENT_KINDS``.
    text : str
        The words heard or said, or why the connection dropped.
    language : str or None
        ISO code of heard words when the robot's ASR says.
    confidence : float or None
        ASR confidence of heard words, 0..1.
    reason : str or None
        Why a ``say_failed`` say was not said (``"HTTP 500 Server Error"``,
        ``"no response.speak.start within 5 s"``, ``"disconnected: ..."``).
    """

    kind: str
    text: str = ""
    language: str | None = None
    confidence: float | None = None
    reason: str | None = None

    def __post_init__(self):
        if self.kind not in EVENT_KINDS:
            raise ConfigError(f"robot event kind must be one of {EVENT_KINDS}, got {self.kind!r}")


@runtime_checkable
class Robot(Protocol):
    """What the live loop needs of a robot. Every call returns at once.

    ``connect`` raises :class:`~sayhi.errors.RobotError` when the robot cannot
    be reached (within the robot's configured timeout); the other calls raise
    it when the connection is lost, until ``connect`` succeeds again.

    Every ``say`` that returned ends in exactly one ``speech_done`` or
    ``say_failed`` event. ``listen`` only listens: the LED and the attention
    are the caller's (``led``, ``attend``). A listen ends in ``heard``, in
    ``user_silent`` (nobody spoke; listen again to go on listening), or in
    nothing after ``stop_listening`` or a ``disconnected``.
    """

    def connect(self) -> None:
        """Connect, or reconnect after a drop; a no-op while connected.

        A successful connection after the link was down (the first one too)
        gives one ``connected`` event.
        """

    def close(self) -> None: ...

    def say(self, text: str, language: str | None = None) -> None:
        """Start saying ``text``; a ``speech_done`` (or ``say_failed``) event follows."""

    def stop_speaking(self) -> None: ...

    def listen(self, language: str | None = None) -> None:
        """Start listening now; ``heard`` or ``user_silent`` follows."""

    def stop_listening(self) -> None: ...

    def attend(self, target: str | None = None) -> None:
        """Look at the visitor (``None``: the nearest user; or a user id)."""

    def led(self, rgb: tuple[int, int, int]) -> None: ...

    def gesture(self, name: str) -> None: ...

    def poll(self) -> list[RobotEvent]:
        """Events since the last call, oldest first; never blocks."""


def open_robot(url: str, *, clock=None, **options) -> Robot:
    """The robot of ``url``, by its scheme in :data:`~sayhi.runtime.ROBOTS`.

    ``clock`` goes to a kind whose ``open_url`` names it (the console);
    ``options`` go to every kind.

    Raises
    ------
    ConfigError
        If the URL's scheme is no registered kind (the message lists them).
    """
    from sayhi.runtime._registry import ROBOTS

    offered = {} if clock is None else {"clock": clock}
    return ROBOTS.open(url, "--robot", offered=offered, **options)
