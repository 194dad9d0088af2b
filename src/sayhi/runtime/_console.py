"""The console robot: prints what a robot would do, hears the visitor from stdin or a script.

``console`` reads the visitor's words from standard input (one line = one
utterance, heard at once). ``console:FILE`` plays a script of timed lines::

    # seconds on the loop's clock, optional [language], the words
    3.2 [de] Hallo, wo sind die Toiletten?
    9.0 Tschüss!

A scripted visitor starts talking at the given second (``user_speaking``),
for about 0.35 s a word, then stops (``user_silent``). The robot hears the
words (``heard``) only if it was listening at some moment while they were
said, as a real robot's speech recogniser would; otherwise the line prints
as missed. Like a Furhat's, a listen ends after ``no_speech_timeout_s`` in
which nobody started talking (``user_silent``, text ``silence_timeout``);
the caller listens again to go on listening. Robot speech takes about 1 s
per 14 characters (``speech_done`` with its text then; says follow one
another). Times come from the ``clock`` option, the loop's own clock, so a
file run as fast as possible stays consistent.

A script's times count from the start of the run, or, with the line
``# times: session`` in it, from the start of each session (every visitor
of a replay says the same lines). In a replay, plain ``console`` plays the
recorded visitors: each visitor who opened speaks at their interaction's
recorded ``utterance_s`` (see ``ReplaySource.visitor_lines``).
"""

from __future__ import annotations

import queue
import re
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from sayhi.errors import ConfigError
from sayhi.runtime._robot import RobotEvent

__all__ = ["ConsoleRobot", "ScriptLine", "open_url", "parse_script"]

WORD_S = 0.35
CHARS_PER_S = 14.0
#: Silence that ends a listen (Furhat's ``no_speech_timeout`` default).
NO_SPEECH_TIMEOUT_S = 8.0
_PER_SESSION = re.compile(r"^\s*#\s*times\s*:\s*session\s*$", re.IGNORECASE | re.MULTILINE)
_LINE = re.compile(r"^\s*(?P<t>\d+(?:\.\d*)?)\s+(?:\[(?P<lang>[a-z]{2,3})\]\s*)?(?P<text>\S.*)$")


@dataclass(frozen=True)
class ScriptLine:
    """One scripted utterance: when it starts, its words, their language."""

    t: float
    text: str
    language: str | None = None

    @property
    def duration_s(self) -> float:
        return max(0.5, WORD_S * len(self.text.split()))


def parse_script(text: str, where: str = "script") -> list[ScriptLine]:
    """Timed lines of a console script (see the module docstring), sorted by time.

    Raises
    ------
    ConfigError
        Naming the line that is not ``SECONDS [LANG] WORDS``.
    """
    lines = []
    for n, raw in enumerate(text.splitlines(), 1):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        m = _LINE.match(raw)
        if not m:
            raise ConfigError(f"{where}, line {n}: expected 'SECONDS [LANG] WORDS', got {raw!r}")
        lines.append(ScriptLine(float(m["t"]), m["text"].strip(), m["lang"]))
    return sorted(lines, key=lambda s: s.t)


class ConsoleRobot:
    """A :class:`~sayhi.runtime.Robot` on the terminal (see the module docstring).

    Parameters
    ----------
    script : list of ScriptLine, optional
        The visitor's timed words; None: read them from ``stdin``.
    clock : callable
        Seconds on the loop's clock.
    out : file
        Where the robot's actions are printed.
    stdin : file
    no_speech_timeout_s : float or None
        A listen in which nobody starts talking ends after this long
        (``user_silent``); None: it lasts until words are heard.
    """

    def __init__(self, script: list[ScriptLine] | None = None, *, clock=time.monotonic,
                 out=None, stdin=None,
                 no_speech_timeout_s: float | None = NO_SPEECH_TIMEOUT_S):  # fmt: skip
        if no_speech_timeout_s is not None and not no_speech_timeout_s > 0:
            raise ConfigError(
                f"no_speech_timeout_s must be a positive number or None, got {no_speech_timeout_s}"
            )
        self.script = list(script) if script is not None else None
        self.per_session: list[ScriptLine] | None = None  # lines to add at each session's start
        self.clock = clock
        self.out = out if out is not None else sys.stdout
        self.stdin = stdin if stdin is not None else sys.stdin
        self.no_speech_timeout_s = no_speech_timeout_s
        self.listening = False
        self.actions: list[tuple[float, str, tuple]] = []  # what it was asked to do
        self._events: list[tuple[float, RobotEvent]] = []
        self._speech: list[tuple[float, str]] = []  # (end time, text) of each say, in order
        self._listen_since = 0.0
        self._talk: tuple[ScriptLine, bool] | None = None  # the visitor's line, heard?
        self._typed: queue.Queue = queue.Queue()
        self._connected = False
        self._reading = False

    def add_lines(self, lines: list[ScriptLine], offset_s: float = 0.0) -> None:
        """Let the visitor also say ``lines``, their times shifted by ``offset_s`` (clock)."""
        shifted = [ScriptLine(round(x.t + offset_s, 3), x.text, x.language) for x in lines]
        self.script = sorted([*(self.script or []), *shifted], key=lambda x: x.t)

    def session_started(self, clock_t: float) -> None:
        """A session opened at ``clock_t``: a per-session script starts now."""
        if self.per_session:
            self.add_lines(self.per_session, clock_t)

    # -- Robot interface
    def connect(self) -> None:
        """Start reading stdin (once). No ``connected`` event: a console never drops."""
        self._connected = True
        if self.script is None and not self._reading:
            self._reading = True
            threading.Thread(target=self._read_stdin, name="console-stdin", daemon=True).start()

    def close(self) -> None:
        self._connected = False

    def _act(self, what: str, *args) -> None:
        t = self.clock()
        self.actions.append((t, what, args))
        shown = " ".join(repr(a) if isinstance(a, str) else str(a) for a in args if a is not None)
        print(f"[robot {t:7.2f} s] {what} {shown}".rstrip(), file=self.out, flush=True)

    def say(self, text: str, language: str | None = None) -> None:
        """Print the say; ``speech_done`` when it is over (after any say before it)."""
        self._act("say", text, language)
        start = max([self.clock()] + [end for end, _ in self._speech[-1:]])
        self._speech.append((start + max(0.5, len(text) / CHARS_PER_S), text))

    def stop_speaking(self) -> None:
        """Every say still going or queued ends now (``speech_done``)."""
        self._act("stop_speaking")
        now = self.clock()
        self._speech = [(min(end, now), text) for end, text in self._speech]

    def listen(self, language: str | None = None) -> None:
        """Listen from now; silence for ``no_speech_timeout_s`` ends it (``user_silent``)."""
        if not self.listening:
            self._act("listen", language)
        self.listening = True
        self._listen_since = self.clock()
        if self._talk is not None:
            self._talk = (self._talk[0], True)

    def stop_listening(self) -> None:
        if self.listening:
            self._act("stop_listening")
        self.listening = False

    def attend(self, target: str | None = None) -> None:
        self._act("attend", target or "nearest user")

    def led(self, rgb: tuple[int, int, int]) -> None:
        self._act("led", tuple(rgb))

    def gesture(self, name: str) -> None:
        self._act("gesture", name)

    def poll(self) -> list[RobotEvent]:
        """Events since the last call, oldest first; never blocks."""
        now = self.clock()
        while self._speech and now >= self._speech[0][0]:
            _, text = self._speech.pop(0)
            self._events.append((now, RobotEvent("speech_done", text)))
        self._poll_visitor(now)
        self._poll_silence(now)
        out = [e for _, e in self._events]
        self._events.clear()
        return out

    def _poll_silence(self, now: float) -> None:
        """A listen in which nobody started talking ends after ``no_speech_timeout_s``."""
        limit = self.no_speech_timeout_s
        if not self.listening or limit is None or self._talk is not None:
            return
        if now - self._listen_since >= limit:
            self.listening = False
            print(f"[robot {now:7.2f} s] heard nobody for {limit:g} s: stopped listening",
                  file=self.out, flush=True)  # fmt: skip
            self._events.append((now, RobotEvent("user_silent", "silence_timeout")))

    # -- the visitor
    def _poll_visitor(self, now: float) -> None:
        if self._talk is not None:
            line, heard = self._talk
            if now >= line.t + line.duration_s:
                self._talk = None
                if heard:
                    self._events.append((now, RobotEvent("heard", line.text, line.language, 0.9)))
                    self.listening = False
                else:
                    print(f"[visitor {now:5.2f} s] (not heard: the robot was not listening) "
                          f"{line.text!r}", file=self.out, flush=True)  # fmt: skip
                self._events.append((now, RobotEvent("user_silent")))
        if self._talk is None and self.script and now >= self.script[0].t:
            line = self.script.pop(0)
            self._talk = (line, self.listening)
            print(f"[visitor {now:5.2f} s] says {line.text!r}", file=self.out, flush=True)
            self._events.append((now, RobotEvent("user_speaking")))
        while not self._typed.empty():
            text = self._typed.get_nowait()
            self._events.append((now, RobotEvent("user_speaking")))
            if self.listening:
                self.listening = False
                self._events.append((now, RobotEvent("heard", text, None, 1.0)))
            else:
                print("(not heard: the robot was not listening)", file=self.out, flush=True)
            self._events.append((now, RobotEvent("user_silent")))

    def _read_stdin(self) -> None:
        try:
            for raw in self.stdin:
                if raw.strip():
                    self._typed.put(raw.strip())
        except (OSError, ValueError):  # no terminal (closed or captured stdin): nobody types
            return


def open_url(url: str, *, clock=time.monotonic, **options) -> ConsoleRobot:
    """``console`` (words from stdin) or ``console:FILE`` (a timed script).

    ``clock`` is named, so the live loop gives the console its own clock
    (:class:`~sayhi.runtime.Registry`). Options: ``out``, ``stdin``, ``no_speech_timeout_s`` (see :class:`ConsoleRobot`).

    Raises
    ------
    ConfigError
        If the script file is missing or has a malformed line.
    """
    path = url.partition(":")[2]
    if not path or path == "-":
        return ConsoleRobot(None, clock=clock, **options)
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"console script '{p}' does not exist")
    text = p.read_text(encoding="utf-8")
    lines = parse_script(text, f"'{p}'")
    if not _PER_SESSION.search(text):
        return ConsoleRobot(lines, clock=clock, **options)
    robot = ConsoleRobot([], clock=clock, **options)
    robot.per_session = lines
    return robot
