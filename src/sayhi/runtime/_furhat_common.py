"""What both Furhat adapters share: the robot URL, the event box, the link state.

Both adapters send every command from a worker thread, so a call returns at
once; what the worker learns (words heard, speech done, a dropped link) goes
into an :class:`EventBox` that :meth:`Robot.poll` drains. A dropped link is
remembered: the next call raises :class:`~sayhi.errors.RobotError` until
``connect()`` succeeds again, so the loop notices, says so and retries.
"""

from __future__ import annotations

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
    """Thread-safe events plus the link state of one robot connection.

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

    def put(self, kind: str, text: str = "", **fields) -> None:
        self._events.put(RobotEvent(kind, text, **fields))

    def drain(self) -> list[RobotEvent]:
        out = []
        while True:
            try:
                out.append(self._events.get_nowait())
            except queue.Empty:
                return out

    def up(self) -> None:
        """The link works (again): a ``connected`` event."""
        with self._lock:
            self._lost = None
        self.put("connected", self.where)

    def lost(self, why: str) -> None:
        """The link dropped: one ``disconnected`` event, however many workers notice."""
        with self._lock:
            first = self._lost is None
            if first:
                self._lost = why
        if first:
            self.put("disconnected", f"{self.where}: {why}")

    def closed(self) -> None:
        """Closed on purpose: calls raise, no event."""
        with self._lock:
            self._lost = "closed"

    def check(self) -> None:
        """Raise RobotError if the link is down (a caller must ``connect()`` again)."""
        with self._lock:
            why = self._lost
        if why is not None:
            raise RobotError(
                f"robot {self.where} is not connected ({why}); call connect() to retry"
            )
