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

The socket closing (robot off, network gone) ends in one ``disconnected``
event; later calls raise :class:`~sayhi.errors.RobotError` until ``connect()``.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import logging
import threading
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

import websockets
from furhat_realtime_api import AsyncFurhatClient, Events

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime._furhat_common import EventBox, hex_color, locale_of, split_url

__all__ = ["FurhatRealtimeOptions", "FurhatRealtimeRobot", "open_url"]

log = logging.getLogger(__name__)

#: The Realtime API's port and path (the client library hard-codes both).
DEFAULT_PORT = 9000
PATH = "/v1/events"
#: Errors that mean the socket is gone, not that a request was refused.
LINK_ERRORS = (OSError, websockets.exceptions.WebSocketException, RuntimeError)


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
        Limit of connecting (socket and ``request.auth``).
    no_speech_timeout_s, end_speech_timeout_s : float
        ``request.listen.start``: silence before giving up; pause that ends an utterance.
    listen_led : tuple of int or None
        LED colour while listening (None: leave the LED alone).
    """

    host: str = "localhost"
    port: int = DEFAULT_PORT
    auth_key: str | None = None
    language: str = "de-DE"
    timeout_s: float = 5.0
    no_speech_timeout_s: float = 8.0
    end_speech_timeout_s: float = 1.0
    listen_led: tuple[int, int, int] | None = (0, 90, 255)

    def __post_init__(self):
        if not 0 < self.port < 65536:
            raise ConfigError(f"robot port must be 1..65535, got {self.port}")
        for name in ("timeout_s", "no_speech_timeout_s", "end_speech_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be a positive number, got {getattr(self, name)}")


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

    # -- connection ---------------------------------------------------------
    def connect(self) -> None:
        """Open the socket, authenticate, start the users stream.

        Raises
        ------
        RobotError
            If the socket cannot be opened or ``request.auth`` is refused or unanswered.
        """
        if self._loop is None:
            self._loop = asyncio.new_event_loop()
            threading.Thread(
                target=self._loop.run_forever, name="furhat-realtime", daemon=True
            ).start()
        future = asyncio.run_coroutine_threadsafe(self._connect(), self._loop)
        try:
            future.result(timeout=self.options.timeout_s + 1)
        except (*LINK_ERRORS, TimeoutError, concurrent.futures.TimeoutError) as exc:
            future.cancel()
            why = "no answer" if isinstance(exc, TimeoutError) else (str(exc) or type(exc).__name__)
            raise RobotError(
                f"Furhat Realtime API at ws://{self.options.host}:{self.options.port}{PATH} is not "
                f"reachable ({why}); is the robot on and its Realtime API enabled?"
            ) from exc
        self._box.up()

    async def _connect(self) -> None:
        await self._drop_client()
        client = AsyncFurhatClient(self.options.host, self.options.auth_key)
        client.ws_url = f"ws://{self.options.host}:{self.options.port}{PATH}"
        client.set_logging_level(logging.WARNING)  # its debug log would print the visitor's words
        client.add_handler(Events.response_hear_start, self._on_hear_start)
        client.add_handler(Events.response_hear_end, self._on_hear_end)
        client.add_handler(Events.response_listen_end, self._on_listen_end)
        client.add_handler(Events.response_speak_end, self._on_speak_end)
        client.add_handler(Events.response_users_data, self._on_users)
        try:
            await asyncio.wait_for(client.connect(), self.options.timeout_s)
        except BaseException:
            await _quietly(client.disconnect())
            raise
        self._client = client
        self._order = asyncio.Lock()
        self._voice_language = self._listen_language = None
        asyncio.get_running_loop().create_task(self._watch(client))
        await client.request_users_start()

    async def _watch(self, client: AsyncFurhatClient) -> None:
        await client.ws.wait_closed()
        if client is self._client:  # not closed on purpose
            code = getattr(client.ws, "close_code", None)
            self._box.lost(f"connection closed (code {code})" if code else "connection closed")

    async def _drop_client(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            await _quietly(client.disconnect())

    def close(self) -> None:
        """Stop speech and listening (best effort), close the socket, end the loop thread."""
        if self._loop is None:
            return
        if self._client is not None and self._client.is_connected:
            for stop in (self._client.request_speak_stop, self._client.request_listen_stop):
                asyncio.run_coroutine_threadsafe(_quietly(stop()), self._loop)
        future = asyncio.run_coroutine_threadsafe(self._drop_client(), self._loop)
        try:
            future.result(timeout=self.options.timeout_s)
        except (concurrent.futures.TimeoutError, TimeoutError):
            log.warning("%s: closing the socket took over %s s", self.where, self.options.timeout_s)
        self._box.closed()
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._loop = None

    def _send(self, request: Callable[[AsyncFurhatClient], Awaitable[object]]) -> None:
        """Schedule ``request(client)`` on the loop; a lost link becomes ``disconnected``."""
        self._box.check()
        client = self._client

        async def run():
            try:
                # In call order: a say before a listen must not arrive after it
                # (``stop_robot_start`` would end the listening at once).
                async with self._order:
                    await request(client)
            except LINK_ERRORS as exc:
                self._box.lost(str(exc) or type(exc).__name__)
            except TimeoutError:
                log.warning("%s did not answer a request in time", self.where)

        asyncio.run_coroutine_threadsafe(run(), self._loop)

    # -- the Robot interface ------------------------------------------------
    def say(self, text: str, language: str | None = None) -> None:
        """``request.speak.text`` (after ``request.voice.config`` when the language changes)."""
        voice = locale_of(language) if language else None

        async def speak(client):
            if voice is not None and voice != self._voice_language:
                await client.request_voice_config(language=voice)
                self._voice_language = voice
            await client.request_speak_text(text, abort=False, wait=False)

        self._send(speak)

    def stop_speaking(self) -> None:
        """``request.speak.stop``."""
        self._send(lambda client: client.request_speak_stop())

    def listen(self, language: str | None = None) -> None:
        """Attend the closest user, light the LED, ``request.listen.start`` (config first if new)."""
        lang = locale_of(language or self.options.language)
        self.attend(None)
        if self.options.listen_led is not None:
            self.led(self.options.listen_led)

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
        if self.options.listen_led is not None and self._client is not None:
            await _quietly(self._client.request_led_set(hex_color((0, 0, 0))))

    async def _on_speak_end(self, event: dict) -> None:
        self._box.put("speech_done", str(event.get("text") or ""))

    async def _on_users(self, event: dict) -> None:
        users = event.get("users") or []
        self._users = tuple(str(u["id"]) for u in users if isinstance(u, dict) and "id" in u)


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
