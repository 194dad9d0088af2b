"""The Furhat Remote API robot: REST on port 54321 through the ``furhat-remote-api`` client.

The Remote API's calls block (``say`` with ``blocking=true`` until the speech
is over, ``listen`` until the visitor has spoken or stayed silent), and it has
no path that reports whether the robot is still talking. So every request runs
on one of three worker threads and the caller returns at once:

- *speech*: ``POST /furhat/say?text=..&blocking=true``; when it returns, the
  speech is over (or was stopped by ``/furhat/say/stop``): ``speech_done``;
  refused (an HTTP error status): ``say_failed``.
- *listen*: ``GET /furhat/listen?language=..``, whose ``Status.message`` is
  the words heard, ``SILENCE``, ``INTERRUPTED`` (``/furhat/listen/stop``) or
  ``FAILED``: ``heard`` or ``user_silent``.
- *command*: attend, LED, gesture, the two stops, and every
  ``users_interval_s`` ``GET /furhat/users`` (the users in view, and a
  heartbeat that notices a dropped or hung robot while it is idle).

Every request has a timeout (the client takes only an ``int`` or a
``(connect, read)`` tuple; a ``float`` would mean none) and is not retried. A
request that cannot reach the robot, or gets no answer in time, ends in one
``disconnected`` event; the next call raises :class:`~sayhi.errors.RobotError`
until ``connect()``, which starts a fresh client and fresh workers (a worker
still stuck in a request to the old link is left to finish and is ignored).
"""

from __future__ import annotations

import logging
import queue
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import urllib3.exceptions
from furhat_remote_api import FurhatRemoteAPI
from swagger_client.rest import ApiException

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime._furhat_common import EventBox, hex_color, locale_of, split_url

__all__ = ["FurhatRemoteOptions", "FurhatRemoteRobot", "open_url"]

log = logging.getLogger(__name__)

#: The Remote API's fixed port (the client library hard-codes it too).
DEFAULT_PORT = 54321
#: ``Status.message`` values of ``/furhat/listen`` that are not words.
NOT_WORDS = ("SILENCE", "INTERRUPTED", "FAILED", "")
#: Errors that mean the robot cannot be reached or did not answer in time.
LINK_ERRORS = (urllib3.exceptions.HTTPError, OSError)


@dataclass(frozen=True)
class FurhatRemoteOptions:
    """How to talk to a robot through the Remote API.

    Attributes
    ----------
    host, port : str, int
        Where the Remote API skill listens.
    language : str
        ASR language when ``listen`` is given none (the Remote API's codes, ``de-DE``).
    timeout_s : float
        Limit of connecting, and of one command request (connect, attend, LED,
        gesture, users): no answer within it is a dropped link.
    listen_timeout_s, speech_timeout_s : float
        Limits of a blocking listen / say request (the robot ends a listen
        with ``SILENCE`` itself; these only catch a robot that hangs; the
        users heartbeat notices a hung robot sooner).
    users_interval_s : float or None
        How often to ask ``/furhat/users`` while no command is sent (None:
        never; then a robot that hangs during a say or a listen is noticed
        only after ``speech_timeout_s`` / ``listen_timeout_s``).
    voices : dict of str to str
        Voice name per language (``{"en": "Matthew"}``): ``say(text, language)``
        first sets that voice (``POST /furhat/voice``) when it is not the current one.
    """

    host: str = "localhost"
    port: int = DEFAULT_PORT
    language: str = "de-DE"
    timeout_s: float = 3.0
    listen_timeout_s: float = 60.0
    speech_timeout_s: float = 120.0
    users_interval_s: float | None = 1.0
    voices: dict[str, str] = field(default_factory=dict)

    def __post_init__(self):
        if not 0 < self.port < 65536:
            raise ConfigError(f"robot port must be 1..65535, got {self.port}")
        for name in ("timeout_s", "listen_timeout_s", "speech_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be a positive number, got {getattr(self, name)}")
        if self.users_interval_s is not None and not self.users_interval_s > 0:
            raise ConfigError(
                f"users_interval_s must be a positive number or None, got {self.users_interval_s}"
            )


class _Worker:
    """A daemon thread that runs jobs in order; ``idle`` runs when none comes for a while."""

    def __init__(
        self,
        name: str,
        run: Callable[[Callable[[], None]], None],
        idle: Callable[[], None] | None = None,
        every_s: float | None = None,
    ):
        self._jobs: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self._run, self._idle, self._every_s = run, idle, every_s
        self._thread = threading.Thread(target=self._loop, name=name, daemon=True)
        self._thread.start()

    def submit(self, job: Callable[[], None]) -> None:
        self._jobs.put(job)

    def stop(self) -> None:
        self._jobs.put(None)

    def _loop(self) -> None:
        timeout = self._every_s if self._idle is not None else None
        while True:
            try:
                job = self._jobs.get(timeout=timeout)
            except queue.Empty:
                job = self._idle
            if job is None:
                return
            self._run(job)


class FurhatRemoteRobot:
    """A :class:`~sayhi.runtime.Robot` on the Furhat Remote API. Every call returns at once.

    Parameters
    ----------
    options : FurhatRemoteOptions
    """

    def __init__(self, options: FurhatRemoteOptions):
        self.options = options
        self.where = f"furhat-remote://{options.host}:{options.port}"
        self._box = EventBox(self.where)
        self._api: FurhatRemoteAPI | None = None
        self._workers: dict[str, _Worker] = {}
        self._generation = 0  # one per connection: workers of an older one are ignored
        self._users: tuple[str, ...] = ()
        self._speech_epoch = 0  # stop_speaking drops says not yet sent
        self._voice: str | None = None

    # -- connection ---------------------------------------------------------
    def connect(self) -> None:
        """Check that the Remote API answers (``GET /furhat``) and start fresh workers.

        A no-op while connected.

        Raises
        ------
        RobotError
            If nothing answers at ``host:port`` within ``timeout_s``.
        """
        if self._box.is_up():
            return
        api = self._new_api()
        try:
            api.furhat_get(_request_timeout=(self.options.timeout_s, self.options.timeout_s))
        except (*LINK_ERRORS, ApiException) as exc:
            raise RobotError(
                f"Furhat Remote API at http://{self.options.host}:{self.options.port} is not "
                f"reachable ({_reason(exc)}); is the robot on and its Remote API skill running?"
            ) from exc
        self._retire_workers()
        self._api = api
        self._voice = None
        self._generation += 1
        self._start_workers(self._generation)
        self._box.up()

    def _new_api(self) -> FurhatRemoteAPI:
        """A client of its own for each connection, with no retries (a hang is one timeout)."""
        api = FurhatRemoteAPI(self.options.host)
        config = api.api_client.configuration
        # Its Configuration hangs a stderr handler on the urllib3 logger; the
        # loop reports the link through events, not urllib3's retry chatter.
        for logger in config.logger.values():
            logger.removeHandler(config.logger_stream_handler)
        # The client hard-codes port 54321; a robot (or test) elsewhere is set here.
        config.host = f"http://{self.options.host}:{self.options.port}"
        # urllib3 retries a GET that timed out three times (4x the limit): never here.
        api.api_client.rest_client.pool_manager.connection_pool_kw["retries"] = False
        return api

    def _request(self, method: str, read_s: float | None = None, **params):
        """``self._api.<method>(**params)`` with ``(timeout_s, read_s or timeout_s)`` limits.

        The client takes a ``(connect, read)`` tuple or an ``int``; a ``float`` it ignores.
        """
        limit = (self.options.timeout_s, read_s or self.options.timeout_s)
        return getattr(self._api, method)(**params, _request_timeout=limit)

    def _start_workers(self, generation: int) -> None:
        every = self.options.users_interval_s
        run = partial(self._guarded, generation)
        self._workers = {
            "speech": _Worker("furhat-speech", run),
            "listen": _Worker("furhat-listen", run),
            "command": _Worker("furhat-command", run, self._fetch_users if every else None, every),
        }

    def _retire_workers(self) -> None:
        for worker in self._workers.values():
            worker.stop()
        self._workers = {}

    def close(self) -> None:
        """Stop speech and listening (best effort, within ``timeout_s``) and end the workers."""
        if self._workers and self._box.is_up():
            # not through the command worker: it may be busy, and the box is closed below
            stops = threading.Thread(target=self._stop_all, name="furhat-close", daemon=True)
            stops.start()
            stops.join(self.options.timeout_s)
        self._retire_workers()
        self._box.closed()

    def _stop_all(self) -> None:
        for method in ("say_stop", "listen_stop"):
            try:
                self._request(method)
            except (*LINK_ERRORS, ApiException):
                return

    def _guarded(self, generation: int, job: Callable[[], None]) -> None:
        """Run one request on a worker; a lost link becomes a ``disconnected`` event."""
        if generation != self._generation or not self._box.is_up():
            return  # down or reconnected since: drop requests queued for the old link
        try:
            job()
        except ApiException as exc:  # the robot answered, but refused the request
            log.warning("%s refused a request: %s", self.where, _reason(exc))
        except LINK_ERRORS as exc:
            if generation == self._generation:
                self._box.lost(_reason(exc))

    def _command(self, method: str, **params) -> None:
        """``self._api.<method>(**params)`` on the command worker."""
        self._box.check()
        self._workers["command"].submit(lambda: self._request(method, **params))

    # -- the Robot interface ------------------------------------------------
    def say(self, text: str, language: str | None = None) -> None:
        """``POST /furhat/say`` (blocking on the speech worker); ``speech_done`` or ``say_failed``."""
        token = self._box.begin_say(text)
        epoch = self._speech_epoch
        voice = self.options.voices.get(language or "")

        def job():
            if epoch != self._speech_epoch:  # stopped before it was sent: never said
                self._box.end_say(token)
                return
            self._set_voice(voice)
            try:
                self._request("say", self.options.speech_timeout_s, text=text, blocking=True)
            except ApiException as exc:
                log.warning("%s refused a say: %s", self.where, _reason(exc))
                self._box.end_say(token, _reason(exc))
                return
            self._box.end_say(token)

        self._workers["speech"].submit(job)

    def _set_voice(self, voice: str | None) -> None:
        """``POST /furhat/voice`` when ``voice`` is not the current one; refused: keep the old."""
        if voice is None or voice == self._voice:
            return
        try:
            self._request("set_voice", name=voice)
            self._voice = voice
        except ApiException as exc:
            log.warning("%s refused voice %r: %s", self.where, voice, _reason(exc))

    def stop_speaking(self) -> None:
        """``POST /furhat/say/stop``; the pending say then returns (``speech_done``)."""
        self._speech_epoch += 1
        self._command("say_stop")

    def listen(self, language: str | None = None) -> None:
        """``GET /furhat/listen`` on the listen worker (only that: LED and attention are the caller's)."""
        self._box.check()
        lang = locale_of(language or self.options.language)
        generation = self._generation
        self._workers["listen"].submit(lambda: self._listen_once(lang, generation))

    def _listen_once(self, lang: str, generation: int) -> None:
        try:
            status = self._request("listen", self.options.listen_timeout_s, language=lang)
        except ApiException as exc:  # refused: the listen is over, as after FAILED
            log.warning("%s refused a listen: %s", self.where, _reason(exc))
            kind, text = "user_silent", f"FAILED ({_reason(exc)})"
        else:
            text = (status.message or "").strip() if status is not None else ""
            kind = _listen_event(text)
        if kind is not None and generation == self._generation:  # else: a replaced link
            self._box.put(kind, text, language=lang if kind == "heard" else None)

    def stop_listening(self) -> None:
        """``POST /furhat/listen/stop``; the pending listen returns ``INTERRUPTED`` (no event)."""
        self._command("listen_stop")

    def attend(self, target: str | None = None) -> None:
        """``POST /furhat/attend?user=CLOSEST`` or ``?userid=ID``."""
        where = {"user": "CLOSEST"} if target is None else {"userid": target}
        self._command("attend", **where)

    def led(self, rgb: tuple[int, int, int]) -> None:
        """``POST /furhat/led?red=..&green=..&blue=..``."""
        hex_color(rgb)  # validates
        red, green, blue = rgb
        self._command("set_led", red=red, green=green, blue=blue)

    def gesture(self, name: str) -> None:
        """``POST /furhat/gesture?name=..&blocking=false``."""
        self._command("gesture", name=name, blocking=False)

    def poll(self):
        """Events since the last call, oldest first; never blocks."""
        return self._box.drain()

    def users(self) -> tuple[str, ...]:
        """Ids of the users the robot saw at its last ``/furhat/users`` answer (closest first)."""
        return self._users

    def _fetch_users(self) -> None:
        users = self._request("get_users") or []
        self._users = tuple(str(u.id) for u in users if u.id is not None)


def _listen_event(message: str) -> str | None:
    """The event a listen's ``Status.message`` gives: words, silence, or none (interrupted)."""
    if message in ("SILENCE", "FAILED"):
        return "user_silent"
    return None if message in NOT_WORDS else "heard"


#: urllib3's prefix of a failed request: the pool's or the connection's repr.
_PREFIX = re.compile(r"^(?:HTTPConnection\w*\(.*?\)|<[^>]*>): ")


def _reason(exc: BaseException) -> str:
    """A short why for a failed request (urllib3 nests the cause in ``reason``)."""
    if isinstance(exc, ApiException):
        return f"HTTP {exc.status} {exc.reason}"
    inner = getattr(exc, "reason", None)
    return _PREFIX.sub("", str(inner if isinstance(inner, BaseException) else exc))


def open_url(url: str, **options) -> FurhatRemoteRobot:
    """A Remote API robot for ``furhat-remote://HOST[:PORT]`` (port 54321 by default).

    Parameters
    ----------
    url : str
    **options
        Fields of :class:`FurhatRemoteOptions` other than host and port.
    """
    host, port = split_url(url, "furhat-remote", DEFAULT_PORT)
    try:
        opts = FurhatRemoteOptions(host=host, port=port, **options)
    except TypeError as exc:
        raise ConfigError(f"furhat-remote robot: {exc}") from exc
    return FurhatRemoteRobot(opts)
