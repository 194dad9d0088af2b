"""The Furhat Realtime API robot: a WebSocket through the ``furhat-realtime-api`` client.

The robot runs ``AsyncFurhatClient`` on an asyncio loop in a daemon thread of
its own; each call schedules the request there and returns at once. The
client's events become :class:`~sayhi.runtime.RobotEvent`:

========================  ======================================
``response.hear.start``   ``user_speaking``
``response.hear.end``     ``heard`` (its ``text``; empty: ``user_silent``)
``response.listen.end``   ``user_silent`` when ``cause`` is ``silence_timeout``
``response.speak.end``    ``speech_done`` (its ``text``)
``response.users.data``   :meth:`FurhatRealtimeRobot.users` (ids, closest first)
========================  ======================================

A ``request.speak.text`` that no ``response.speak.start`` answers within
``timeout_s`` ends in ``say_failed``. Every ``heartbeat_s`` a
``request.users.once`` must be answered within ``timeout_s``; a robot that
does not (hung), or the socket closing (robot off, network gone), ends in one
``disconnected`` event, and later calls raise
:class:`~sayhi.errors.RobotError` until ``connect()``.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from furhat_realtime_api import AsyncFurhatClient, Events
from websockets.exceptions import WebSocketException

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime._furhat_common import EventBox, hex_color, locale_of, split_url

__all__ = ["FurhatRealtimeOptions", "FurhatRealtimeRobot", "open_url"]

log = logging.getLogger(__name__)

#: The Realtime API's port and path (the client library hard-codes both).
DEFAULT_PORT = 9000
PATH = "/v1/events"
#: Errors that mean the socket is gone, not that a request was refused.
LINK_ERRORS = (OSError, WebSocketException, RuntimeError)
#: Longest wait for a socket to close (a hung robot never finishes the closing handshake).
CLOSE_S = 0.5


@dataclass(frozen=True)
class FurhatRealtimeOptions:
    """How to talk to a robot through the Realtime API.

    Attributes
    ----------
    host, port : str, int
        Where the Realtime API listens (``ws://HOST:PORT/v1/events``).
    auth_key : str or None
        The robot's Realtime API key, when it requires one.
    language : str
        ASR language when ``listen`` is given none.
    timeout_s : float
        Limit of connecting (socket, ``request.auth``), of an answer to a
        request (``response.speak.start``, the heartbeat's ``response.users.data``).
    no_speech_timeout_s, end_speech_timeout_s : float
        ``request.listen.start``: silence before giving up; pause that ends an utterance.
    heartbeat_s : float or None
        How often to send ``request.users.once`` to notice a hung robot (None: never).
    """

    host: str = "localhost"
    port: int = DEFAULT_PORT
    auth_key: str | None = None
    language: str = "de-DE"
    timeout_s: float = 5.0
    no_speech_timeout_s: float = 8.0
    end_speech_timeout_s: float = 1.0
    heartbeat_s: float | None = 1.0

    def __post_init__(self):
        if not 0 < self.port < 65536:
            raise ConfigError(f"robot port must be 1..65535, got {self.port}")
        for name in ("timeout_s", "no_speech_timeout_s", "end_speech_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be a positive number, got {getattr(self, name)}")
        if self.heartbeat_s is not None and not self.heartbeat_s > 0:
            raise ConfigError(
                f"heartbeat_s must be a positive number or None, got {self.heartbeat_s}"
            )


class FurhatRealtimeRobot:
    """A :class:`~sayhi.runtime.Robot` on the Furhat Realtime API. Every call returns at once.

    Parameters
    ----------
    options : FurhatRealtimeOptions
    """

    def __init__(self, options: FurhatRealtimeOptions):
        self.options = options
        self.where = f"furhat-realtime://{options.host}:{options.port}"
        self._box = EventBox(self.where)
        self._loop: asyncio.AbstractEventLoop | None = None
        self._client: AsyncFurhatClient | None = None
        self._users: tuple[str, ...] = ()
        self._voice_language: str | None = None
        self._listen_language: str | None = None
        self._order: asyncio.Lock | None = None  # created on the loop
        self._unstarted: dict[int, str] = {}  # says sent, not yet started (loop thread only)
        self._tasks: set[asyncio.Task] = set()

    # -- connection ---------------------------------------------------------
    def connect(self) -> None:
        """Open the socket, authenticate, start the users stream; a no-op while connected.

        Raises
        ------
        RobotError
            If the socket cannot be opened or ``request.auth`` is refused, or
            either takes longer than ``timeout_s``.
        """
        if self._box.is_up():
            return
        if self._loop is None:
            self._loop = asyncio.new_event_loop()
            threading.Thread(
                target=self._loop.run_forever, name="furhat-realtime", daemon=True
            ).start()
        future = asyncio.run_coroutine_threadsafe(self._connect(), self._loop)
        try:
            future.result(timeout=self.options.timeout_s + CLOSE_S)  # _connect keeps the limit
        except (*LINK_ERRORS, TimeoutError) as exc:
            future.cancel()
            why = "no answer" if isinstance(exc, TimeoutError) else (str(exc) or type(exc).__name__)
            raise RobotError(
                f"Furhat Realtime API at ws://{self.options.host}:{self.options.port}{PATH} is not "
                f"reachable ({why}); is the robot on and its Realtime API enabled?"
            ) from exc

    async def _connect(self) -> None:
        await self._drop_client()
        client = AsyncFurhatClient(self.options.host, self.options.auth_key)
        client.ws_url = f"ws://{self.options.host}:{self.options.port}{PATH}"
        client.set_logging_level(logging.WARNING)  # its debug log would print the visitor's words
        for kind, handler in self._handlers().items():
            client.add_handler(kind, handler)
        try:
            # one deadline for the socket, request.auth and request.users.start
            await asyncio.wait_for(_open(client), self.options.timeout_s)
        except BaseException:
            await _abandon(client, graceful=False)
            raise
        self._client = client
        self._order = asyncio.Lock()
        self._voice_language = self._listen_language = None
        self._unstarted = {}
        self._spawn(self._watch(client))
        if self.options.heartbeat_s is not None:
            self._spawn(self._heartbeat(client))
        self._box.up()  # on the loop, so that a drop noticed there comes after it

    def _spawn(self, coro: Awaitable[None]) -> None:
        """A task on the loop, kept until done (the loop itself holds tasks only weakly)."""
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    def _handlers(self) -> dict[str, Callable[[dict], Awaitable[None]]]:
        return {
            Events.response_hear_start: self._on_hear_start,
            Events.response_hear_end: self._on_hear_end,
            Events.response_listen_end: self._on_listen_end,
            Events.response_speak_start: self._on_speak_start,
            Events.response_speak_end: self._on_speak_end,
            Events.response_users_data: self._on_users,
        }

    async def _watch(self, client: AsyncFurhatClient) -> None:
        await client.ws.wait_closed()
        code = getattr(client.ws, "close_code", None)
        self._lose(client, f"connection closed (code {code})" if code else "connection closed")

    async def _heartbeat(self, client: AsyncFurhatClient) -> None:
        """``request.users.once`` every ``heartbeat_s``; no answer in ``timeout_s``: a hung robot."""
        while client is self._client:
            await asyncio.sleep(self.options.heartbeat_s)
            if client is not self._client:
                return
            try:
                await asyncio.wait_for(client.request_users_once(), self.options.timeout_s)
            except TimeoutError:
                self._lose(client, f"no answer within {self.options.timeout_s:g} s")
            except LINK_ERRORS as exc:
                self._lose(client, str(exc) or type(exc).__name__)

    def _lose(self, client: AsyncFurhatClient, why: str) -> None:
        """The link of ``client`` is gone (unless it was closed or replaced on purpose)."""
        if client is not self._client:
            return
        self._box.lost(why)  # first: a call from now on raises instead of scheduling
        self._client = None
        if client.ws is not None:
            client.ws.transport.abort()

    async def _drop_client(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            await _abandon(client, graceful=True)

    def close(self) -> None:
        """Stop speech and listening (best effort), close the socket, end the loop thread."""
        if self._loop is None:
            return
        self._box.closed()
        future = asyncio.run_coroutine_threadsafe(self._shut_down(), self._loop)
        try:
            future.result(timeout=3 * CLOSE_S)
        except TimeoutError:
            log.warning("%s: closing the socket took over %s s", self.where, 3 * CLOSE_S)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._loop = None

    async def _shut_down(self) -> None:
        client = self._client
        if client is not None and client.is_connected:
            for stop in (client.request_speak_stop, client.request_listen_stop):
                await _quietly(asyncio.wait_for(stop(), CLOSE_S))
        await self._drop_client()
        for task in asyncio.all_tasks():
            if task is not asyncio.current_task():
                task.cancel()

    def _send(self, request: Callable[[AsyncFurhatClient], Awaitable[object]]) -> None:
        """Schedule ``request(client)`` on the loop; a lost link becomes ``disconnected``."""
        self._box.check()
        self._schedule(request)

    def _schedule(
        self, request: Callable[[AsyncFurhatClient], Awaitable[object]], say: int | None = None
    ) -> None:
        """Run ``request(client)`` on the loop, in call order; ``say``: the say it sends."""
        client, order = self._client, self._order

        async def run():
            try:
                # In call order: a say before a listen must not arrive after it
                # (``stop_robot_start`` would end the listening at once).
                async with order:
                    if client is not None and client is self._client:  # else: dropped since
                        await request(client)
            except LINK_ERRORS as exc:
                self._lose(client, str(exc) or type(exc).__name__)
            except Exception as exc:  # a bug must not leave a say without its end
                log.exception("%s: a request failed", self.where)
                if say is not None:
                    self._box.end_say(say, type(exc).__name__)

        asyncio.run_coroutine_threadsafe(run(), self._loop)

    # -- the Robot interface ------------------------------------------------
    def say(self, text: str, language: str | None = None) -> None:
        """``request.speak.text`` (after ``request.voice.config`` when the language changes).

        ``speech_done`` follows with ``response.speak.end``; ``say_failed`` when
        no ``response.speak.start`` comes within ``timeout_s``.
        """
        token = self._box.begin_say(text)
        voice = locale_of(language) if language else None

        async def speak(client):
            await self._set_voice(client, voice)
            self._unstarted[token] = text
            await client.request_speak_text(text, abort=False, wait=False)
            self._spawn(self._expect_start(token))

        self._schedule(speak, say=token)

    async def _set_voice(self, client: AsyncFurhatClient, voice: str | None) -> None:
        """``request.voice.config`` for a new language; unanswered: say it in the old voice."""
        if voice is None or voice == self._voice_language:
            return
        try:
            await asyncio.wait_for(
                client.request_voice_config(language=voice), self.options.timeout_s
            )
            self._voice_language = voice
        except TimeoutError:
            log.warning("%s did not answer request.voice.config in time", self.where)

    async def _expect_start(self, token: int) -> None:
        await asyncio.sleep(self.options.timeout_s)
        if self._unstarted.pop(token, None) is not None:
            self._box.end_say(token, f"no response.speak.start within {self.options.timeout_s:g} s")

    def stop_speaking(self) -> None:
        """``request.speak.stop``."""
        self._send(lambda client: client.request_speak_stop())

    def listen(self, language: str | None = None) -> None:
        """``request.listen.start`` (config first if new); only that: LED and attention are the caller's."""
        lang = locale_of(language or self.options.language)

        async def start(client):
            if lang != self._listen_language:
                await client.request_listen_config(languages=[lang])
                self._listen_language = lang
            await client.request_listen_start(
                partial=False,
                concat=True,
                stop_no_speech=True,
                stop_robot_start=True,
                stop_user_end=True,
                resume_robot_end=False,
                no_speech_timeout=self.options.no_speech_timeout_s,
                end_speech_timeout=self.options.end_speech_timeout_s,
            )

        self._send(start)

    def stop_listening(self) -> None:
        """``request.listen.stop``."""
        self._send(lambda client: client.request_listen_stop())

    def attend(self, target: str | None = None) -> None:
        """``request.attend.user`` with ``user_id`` ``closest`` or the given id."""
        self._send(lambda client: client.request_attend_user(target or "closest"))

    def led(self, rgb: tuple[int, int, int]) -> None:
        """``request.led.set`` with ``color`` ``#RRGGBB``."""
        color = hex_color(rgb)
        self._send(lambda client: client.request_led_set(color))

    def gesture(self, name: str) -> None:
        """``request.gesture.start`` (not waiting for its end)."""
        self._send(lambda client: client.request_gesture_start(name=name, wait=False))

    def poll(self):
        """Events since the last call, oldest first; never blocks."""
        return self._box.drain()

    def users(self) -> tuple[str, ...]:
        """Ids of the users in the last ``response.users.data`` (closest first)."""
        return self._users

    # -- the client's events (on the loop thread) ---------------------------
    async def _on_hear_start(self, event: dict) -> None:
        self._box.put("user_speaking")

    async def _on_hear_end(self, event: dict) -> None:
        text = str(event.get("text") or "").strip()
        if text:
            self._box.put("heard", text, language=self._listen_language)
        else:
            self._box.put("user_silent")

    async def _on_listen_end(self, event: dict) -> None:
        if event.get("cause") == "silence_timeout":
            self._box.put("user_silent", "silence_timeout")

    async def _on_speak_start(self, event: dict) -> None:
        text = str(event.get("text") or "")
        same = [token for token, said in self._unstarted.items() if said == text]
        if same or self._unstarted:
            self._unstarted.pop(same[0] if same else next(iter(self._unstarted)))

    async def _on_speak_end(self, event: dict) -> None:
        token = self._box.pending_say(str(event.get("text") or ""))
        if token is not None:
            self._unstarted.pop(token, None)
            self._box.end_say(token)

    async def _on_users(self, event: dict) -> None:
        users = event.get("users") or []
        self._users = tuple(str(u["id"]) for u in users if isinstance(u, dict) and "id" in u)


async def _open(client: AsyncFurhatClient) -> None:
    await client.connect()
    await client.request_users_start()


async def _abandon(client: AsyncFurhatClient, graceful: bool) -> None:
    """Close ``client``'s socket (``graceful``: try the closing handshake for ``CLOSE_S``)."""
    try:
        if graceful:
            await asyncio.wait_for(client.disconnect(), CLOSE_S)
        elif client._listen_task is not None:  # the client's reader would outlive the socket
            client._listen_task.cancel()
    except (*LINK_ERRORS, TimeoutError):
        pass
    finally:
        if client.ws is not None:
            client.ws.transport.abort()
        client.is_connected = False


async def _quietly(awaitable: Awaitable[object]) -> None:
    """Await, ignoring a link that is already gone (closing, best-effort stops)."""
    try:
        await awaitable
    except (*LINK_ERRORS, TimeoutError):
        pass


def open_url(url: str, **options) -> FurhatRealtimeRobot:
    """A Realtime API robot for ``furhat-realtime://HOST[:PORT]`` (port 9000 by default).

    Parameters
    ----------
    url : str
    **options
        Fields of :class:`FurhatRealtimeOptions` other than host and port.
    """
    host, port = split_url(url, "furhat-realtime", DEFAULT_PORT)
    try:
        opts = FurhatRealtimeOptions(host=host, port=port, **options)
    except TypeError as exc:
        raise ConfigError(f"furhat-realtime robot: {exc}") from exc
    return FurhatRealtimeRobot(opts)
