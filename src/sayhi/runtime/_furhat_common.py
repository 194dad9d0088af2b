"""What both Furhat adapters share: the robot URL, the event box, the link state.

Both adapters send every command from a worker thread, so a call returns at
once; what the worker learns (words heard, speech done, a dropped link) goes
into an :class:`EventBox` that :meth:`Robot.poll` drains. A dropped link is
remembered: the next call raises :class:`~sayhi.errors.RobotError` until
``connect()`` succeeds again, so the loop notices, says so and retries.
"""

from __future__ import annotations

import itertools
import queue
import threading
from urllib.parse import urlsplit

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime._robot import RobotEvent

__all__ = ["EventBox", "hex_color", "locale_of", "split_url"]

#: Language code -> the locale Furhat's ASR and voices are configured with.
LOCALES = {"de": "de-DE", "en": "en-US"}


def locale_of(language: str) -> str:
    """``"de"`` -> ``"de-DE"``; a code with a region (``"en-GB"``) is kept as it is."""
    return language if "-" in language else LOCALES.get(language, language)


def split_url(url: str, scheme: str, default_port: int) -> tuple[str, int]:
    """``(host, port)`` of ``SCHEME://HOST[:PORT]``.

    Raises
    ------
    ConfigError
        If the URL has another scheme, no host, a path, or a bad port.
    """
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = -1
    if parts.scheme != scheme or not parts.hostname or parts.path not in ("", "/") or port == -1:
        raise ConfigError(f"robot URL must look like {scheme}://HOST[:PORT], got {url!r}")
    return parts.hostname, port or default_port


def hex_color(rgb: tuple[int, int, int]) -> str:
    """``(255, 0, 16)`` -> ``"#FF0010"``; each channel must be 0..255."""
    if len(rgb) != 3 or any(not isinstance(c, int) or not 0 <= c <= 255 for c in rgb):
        raise ConfigError(f"LED colour must be three integers 0..255, got {rgb!r}")
    return "#{:02X}{:02X}{:02X}".format(*rgb)


class EventBox:
    """Thread-safe events, the link state and the pending says of one robot connection.

    Every ``say`` the robot accepted is registered with :meth:`begin_say` and
    ends in exactly one event: ``speech_done`` (said, or stopped) or
    ``say_failed`` (refused, unanswered, or the link dropped first).

    Parameters
    ----------
    where : str
        The robot's address, for messages (``furhat-remote://host:port``).
    """

    def __init__(self, where: str):
        self.where = where
        self._events: queue.SimpleQueue[RobotEvent] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._lost: str | None = "not connected"
        self._says: dict[int, str] = {}  # token -> text, oldest first
        self._tokens = itertools.count(1)

    def put(self, kind: str, text: str = "", **fields) -> None:
        """Queue one event for :meth:`drain`."""
        self._events.put(RobotEvent(kind, text, **fields))

    def drain(self) -> list[RobotEvent]:
        """The events queued so far, oldest first; never blocks."""
        out = []
        while True:
            try:
                out.append(self._events.get_nowait())
            except queue.Empty:
                return out

    def is_up(self) -> bool:
        """Whether the link works (connected, not dropped, not closed)."""
        with self._lock:
            return self._lost is None

    def up(self) -> None:
        """The link works (again): one ``connected`` event, only if it was down."""
        with self._lock:
            was_down, self._lost = self._lost is not None, None
        if was_down:
            self.put("connected", self.where)

    def lost(self, why: str) -> None:
        """The link dropped: one ``disconnected`` event, then ``say_failed`` for each pending say.

        However many workers notice, only the first call has an effect.
        """
        with self._lock:
            first = self._lost is None
            if first:
                self._lost = why
                pending, self._says = self._says, {}
        if first:
            self.put("disconnected", f"{self.where}: {why}")
            for text in pending.values():
                self.put("say_failed", text, reason=f"disconnected: {why}")

    def closed(self) -> None:
        """Closed on purpose: calls raise, no event, pending says are forgotten."""
        with self._lock:
            self._lost = "closed"
            self._says = {}

    def check(self) -> None:
        """Raise RobotError if the link is down (a caller must ``connect()`` again)."""
        with self._lock:
            self._raise_if_down()

    def _raise_if_down(self) -> None:
        if self._lost is not None:
            raise RobotError(
                f"robot {self.where} is not connected ({self._lost}); call connect() to retry"
            )

    def begin_say(self, text: str) -> int:
        """Register a say the robot is about to get; its token for :meth:`end_say`.

        Raises
        ------
        RobotError
            If the link is down (the say is not registered).
        """
        with self._lock:
            self._raise_if_down()
            token = next(self._tokens)
            self._says[token] = text
            return token

    def end_say(self, token: int, failure: str | None = None) -> None:
        """``speech_done`` (``failure`` None) or ``say_failed``; nothing if the say already ended."""
        with self._lock:
            text = self._says.pop(token, None)
        if text is None:
            return
        if failure is None:
            self.put("speech_done", text)
        else:
            self.put("say_failed", text, reason=failure)

    def pending_say(self, text: str) -> int | None:
        """Token of the oldest pending say of ``text``, else of the oldest pending say."""
        with self._lock:
            same = [token for token, said in self._says.items() if said == text]
            return same[0] if same else next(iter(self._says), None)
