"""The live status line of ``sayhi run`` on a terminal: one line, rewritten in place.

``idle  sessions 3  frames 1234 (0 dropped)  p99 7.4 ms  robot up`` (a file
adds its media time: the progress of a replay). At most every ``every_s``
seconds, with ``\\r``, and only when the stream is a terminal: a log file or
a pipe gets nothing. Nothing about a person is shown. Operator notices go
through :meth:`StatusLine.notice`, which clears the line first.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable

__all__ = ["StatusLine", "status_text"]


def status_text(fields: dict) -> str:
    """The line for :meth:`LiveLoop.status_fields <sayhi.runtime.LiveLoop.status_fields>`."""
    robot = "up" if fields["robot_up"] else "DOWN"
    at = "" if fields.get("t") is None else f"  at {fields['t']:.1f} s"
    return (f"{fields['state']}  sessions {fields['sessions']}  frames {fields['frames']} "
            f"({fields['dropped']} dropped)  p99 {fields['p99_ms']:.1f} ms  robot {robot}{at}")  # fmt: skip


class StatusLine:
    """A line rewritten in place on a terminal (see the module docstring).

    Parameters
    ----------
    stream : text stream
        Usually ``sys.stderr``; nothing is written unless ``stream.isatty()``.
    every_s : float
        Least seconds between two rewrites.
    clock : callable
        Seconds (monotonic).
    """

    def __init__(
        self, stream, *, every_s: float = 0.5, clock: Callable[[], float] = time.monotonic
    ):
        self.stream, self.every_s, self.clock = stream, every_s, clock
        isatty = getattr(stream, "isatty", None)
        self.live = bool(isatty and isatty())
        self._last = -math.inf
        self._width = 0
        self._lock = threading.Lock()  # notices come from the robot's and back-end's threads

    def update(self, fields: Callable[[], dict]) -> bool:
        """Rewrite the line with ``status_text(fields())`` if it is due; whether it was."""
        if not self.live:
            return False
        now = self.clock()
        if now - self._last < self.every_s:
            return False
        self._last = now
        text = status_text(fields())
        with self._lock:
            self.stream.write("\r" + text.ljust(self._width))
            self.stream.flush()
            self._width = len(text)
        return True

    def notice(self, line: str) -> None:
        """Print an operator's line on a line of its own (the status line comes back after)."""
        with self._lock:
            self._clear()
            print(line, file=self.stream, flush=True)
        self._last = -math.inf

    def close(self) -> None:
        """Clear the line (the run's summary follows)."""
        with self._lock:
            self._clear()

    def _clear(self) -> None:
        if self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0
