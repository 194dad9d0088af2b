"""Stand-ins for a Furhat robot on 127.0.0.1, speaking the documented protocols.

- :class:`FakeRemoteFurhat`: the Remote API's REST paths and query parameters
  as the ``furhat-remote-api`` 1.0.2 client's OpenAPI description declares them
  (``swagger_client/api/furhat_api.py``): a request with a parameter it does
  not declare, a missing required one or a bad value gets HTTP 400 and is
  listed in ``errors``.
- :class:`FakeRealtimeFurhat`: the Realtime API's ``ws://HOST:PORT/v1/events``
  messages as the ``furhat-realtime-api`` 0.1.3 client and its README name
  them (``request.*`` in, ``response.*`` out).

Both record what they received, can hold speech and listening until the test
releases them (so a test can show that the caller did not wait), and can drop
every connection and come back on the same port. They misbehave on command:
refuse a say (:meth:`FakeRemoteFurhat.refuse`, ``FakeRealtimeFurhat.refuse_speech``),
hang (``hold()``: no answer at all), drop and restart, never answer
``request.auth`` (``answer_auth``).
"""

from __future__ import annotations

import asyncio
import json
import queue
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from urllib.parse import parse_qsl, urlsplit

import websockets
from websockets.asyncio.server import serve

WAIT_S = 20.0  # longest a held request waits (a test that forgets to release)


def _bool(value: str) -> bool:
    if value.lower() not in ("true", "false"):
        raise ValueError(f"not a boolean: {value!r}")
    return value.lower() == "true"


def _byte(value: str) -> int:
    number = int(value)
    if not 0 <= number <= 255:
        raise ValueError(f"not 0..255: {value}")
    return number


def _attend_user(value: str) -> str:
    if value.upper() not in ("CLOSEST", "OTHER", "RANDOM"):
        raise ValueError(f"user must be closest, other or random, got {value!r}")
    return value


def _location(value: str) -> str:
    if len([float(v) for v in value.split(",")]) != 3:
        raise ValueError(f"location must be x,y,z, got {value!r}")
    return value


def wait_event(robot, kind: str, timeout: float = WAIT_S) -> list:
    """Poll ``robot`` until an event of ``kind`` comes; all events polled, in order.

    The deadline only stops a broken test from hanging; it is no timing check.
    """
    seen, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline:
        seen += robot.poll()
        if any(e.kind == kind for e in seen):
            return seen
        time.sleep(0.01)
    raise AssertionError(f"no {kind!r} event within {timeout} s; got {seen}")


# (method, path) -> (declared query parameters with their parser, required ones)
REMOTE_SPEC = {
    ("GET", "/furhat"): ({}, ()),
    ("POST", "/furhat/say"): (
        {"text": str, "url": str, "blocking": _bool, "lipsync": _bool, "abort": _bool},
        (),
    ),
    ("POST", "/furhat/say/stop"): ({}, ()),
    ("GET", "/furhat/listen"): ({"language": str}, ()),
    ("POST", "/furhat/listen/stop"): ({}, ()),
    ("POST", "/furhat/attend"): ({"user": _attend_user, "userid": str, "location": _location}, ()),
    ("POST", "/furhat/led"): ({"red": _byte, "green": _byte, "blue": _byte}, ()),
    ("POST", "/furhat/gesture"): ({"name": str, "blocking": _bool}, ()),
    ("GET", "/furhat/gestures"): ({}, ()),
    ("GET", "/furhat/users"): ({}, ()),
    ("GET", "/furhat/voices"): ({}, ()),
    ("POST", "/furhat/voice"): ({"name": str}, ("name",)),
}


@dataclass
class Call:
    method: str
    path: str
    query: dict = field(default_factory=dict)


class FakeRemoteFurhat:
    """A Furhat Remote API on 127.0.0.1 (port chosen by the OS unless given).

    Parameters
    ----------
    hold_speech : bool
        A blocking ``say`` returns only after :meth:`finish_speech` or ``/furhat/say/stop``.
    """

    def __init__(self, port: int = 0, hold_speech: bool = False):
        self.calls: list[Call] = []
        self.errors: list[str] = []
        self.users: list[dict] = []
        self.hold_speech = hold_speech
        self.released = threading.Event()  # cleared by hold(): requests wait for release()
        self.released.set()
        self.refused: dict[str, int] = {}  # path -> HTTP status it answers with
        self._cut_held = False  # release(cut=True): held requests get no answer
        self._heard: queue.Queue[str] = queue.Queue()
        self._speech_done = threading.Event()
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._dropped = False
        self._start(port)

    # -- the server ---------------------------------------------------------
    def _start(self, port: int) -> None:
        fake = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def log_message(self, *args):  # quiet
                pass

            def do_GET(self):
                fake._handle(self, "GET")

            def do_POST(self):
                fake._handle(self, "POST")

        self._server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        self._server.daemon_threads = True
        self.port = self._server.server_address[1]
        self._dropped = False
        threading.Thread(target=self._server.serve_forever, args=(0.05,), daemon=True).start()

    @property
    def url(self) -> str:
        return f"furhat-remote://127.0.0.1:{self.port}"

    def _handle(self, req: BaseHTTPRequestHandler, method: str) -> None:
        parts = urlsplit(req.path)
        length = int(req.headers.get("Content-Length") or 0)
        if length:
            req.rfile.read(length)
        query = dict(parse_qsl(parts.query, keep_blank_values=True))
        error = self._validate(method, parts.path, query)
        with self._lock:
            self.calls.append(Call(method, parts.path, query))
            if error:
                self.errors.append(error)
            self._arrived.notify_all()
        if error:
            return self._reply(req, 400, {"success": False, "message": error})
        held = not self.released.is_set()
        self.released.wait(WAIT_S)
        if parts.path in self.refused:
            status = self.refused[parts.path]
            return self._reply(req, status, {"success": False, "message": "refused"})
        body = None if held and self._cut_held else self._answer(method, parts.path, query)
        if self._dropped or body is None:
            req.close_connection = True
            req.connection.shutdown(2)  # the link drops: no answer at all
            return
        self._reply(req, 200, body)

    def _validate(self, method: str, path: str, query: dict) -> str | None:
        spec = REMOTE_SPEC.get((method, path))
        if spec is None:
            return f"{method} {path}: no such path in the Remote API"
        declared, required = spec
        for name, value in query.items():
            if name not in declared:
                return f"{method} {path}: undeclared parameter {name!r}"
            try:
                declared[name](value)
            except ValueError as exc:
                return f"{method} {path}: {name}: {exc}"
        missing = [name for name in required if name not in query]
        return f"{method} {path}: missing {missing}" if missing else None

    def _answer(self, method: str, path: str, query: dict):
        ok = {"success": True, "message": ""}
        if path == "/furhat":
            return "hello world"
        if path == "/furhat/say":
            if self.hold_speech and _bool(query.get("blocking", "false")):
                self._speech_done.clear()
                self._speech_done.wait(WAIT_S)
            return ok
        if path == "/furhat/say/stop":
            self._speech_done.set()
            return ok
        if path == "/furhat/listen":
            try:
                words = self._heard.get(timeout=WAIT_S)
            except queue.Empty:
                words = "SILENCE"
            return None if words is None else {"success": True, "message": words}
        if path == "/furhat/listen/stop":
            self._heard.put("INTERRUPTED")
            return ok
        if path == "/furhat/users":
            return self.users
        if path in ("/furhat/gestures", "/furhat/voices"):
            return []
        return ok

    @staticmethod
    def _reply(req: BaseHTTPRequestHandler, status: int, body) -> None:
        data = json.dumps(body).encode()
        req.send_response(status)
        req.send_header("Content-Type", "application/json")
        req.send_header("Content-Length", str(len(data)))
        req.end_headers()
        req.wfile.write(data)

    # -- what a test does ---------------------------------------------------
    def user_says(self, words: str) -> None:
        """The pending (or next) listen returns these words (or ``SILENCE``)."""
        self._heard.put(words)

    def silence(self) -> None:
        """The pending (or next) listen returns ``SILENCE`` (nobody spoke)."""
        self._heard.put("SILENCE")

    def finish_speech(self) -> None:
        self._speech_done.set()

    def refuse(self, path: str, status: int = 500) -> None:
        """From now on ``path`` is answered with HTTP ``status`` (``/furhat/say``: a refused say)."""
        self.refused[path] = status

    def hold(self) -> None:
        """From now on every request waits for :meth:`release` (a robot that answers slowly)."""
        self._cut_held = False
        self.released.clear()

    def release(self, cut: bool = False) -> None:
        """Answer the held requests (``cut``: drop their connections unanswered, a robot that
        hung and came back)."""
        self._cut_held = cut
        self.released.set()

    def wait_for(self, path: str, count: int = 1, timeout: float = WAIT_S) -> list[Call]:
        """The calls to ``path`` once at least ``count`` have arrived."""
        with self._arrived:
            self._arrived.wait_for(
                lambda: len([c for c in self.calls if c.path == path]) >= count, timeout
            )
            return [c for c in self.calls if c.path == path]

    def paths(self) -> list[str]:
        with self._lock:
            return [c.path for c in self.calls if c.path != "/furhat/users"]

    def received(self) -> list[Call]:
        """Every call so far, in arrival order (a copy)."""
        with self._lock:
            return list(self.calls)

    def drop(self) -> None:
        """Every connection drops and nothing listens on the port any more."""
        self._dropped = True
        self._heard.put(None)  # a pending listen dies without an answer
        self._speech_done.set()
        self.released.set()
        self._server.shutdown()
        self._server.server_close()

    def restart(self) -> None:
        """Come back on the same port (the robot rebooted)."""
        self._heard = queue.Queue()
        self._start(self.port)

    def close(self) -> None:
        if not self._dropped:
            self.drop()


# Realtime API: request type -> (allowed fields, required fields). Every
# request may carry ``request_id`` (the client adds one when it awaits an answer).
REALTIME_SPEC = {
    "request.auth": ({"key"}, ()),
    "request.speak.text": ({"text", "abort", "monitor_words"}, ("text",)),
    "request.speak.stop": (set(), ()),
    "request.listen.config": ({"languages", "phrases"}, ("languages",)),
    "request.listen.start": (
        {
            "partial",
            "concat",
            "stop_no_speech",
            "stop_robot_start",
            "stop_user_end",
            "resume_robot_end",
            "no_speech_timeout",
            "end_speech_timeout",
        },
        (),
    ),
    "request.listen.stop": (set(), ()),
    "request.voice.config": (
        {"voice_id", "name", "gender", "language", "provider", "input_language"},
        (),
    ),
    "request.voice.status": ({"voice_id", "voice_list"}, ()),
    "request.attend.user": ({"user_id"}, ("user_id",)),
    "request.attend.location": ({"x", "y", "z"}, ("x", "y", "z")),
    "request.gesture.start": ({"name", "intensity", "duration", "monitor"}, ("name",)),
    "request.led.set": ({"color"}, ("color",)),
    "request.users.start": (set(), ()),
    "request.users.stop": (set(), ()),
    "request.users.once": (set(), ()),
}


class FakeRealtimeFurhat:
    """A Furhat Realtime API on ``ws://127.0.0.1:PORT/v1/events``.

    Parameters
    ----------
    auth_key : str or None
        When set, ``request.auth`` must carry it.
    hold_speech : bool
        ``response.speak.end`` comes only after :meth:`finish_speech` or ``request.speak.stop``.
    answer_auth : bool
        False: a robot that never answers ``request.auth``.
    """

    def __init__(
        self,
        port: int = 0,
        auth_key: str | None = None,
        hold_speech: bool = False,
        answer_auth: bool = True,
    ):
        self.requests: list[dict] = []
        self.released = threading.Event()  # cleared: requests after auth wait for release()
        self.released.set()
        self.errors: list[str] = []
        self.auth_key, self.hold_speech, self.answer_auth = auth_key, hold_speech, answer_auth
        self.refuse_speech = False  # True: request.speak.text gets no answer at all
        self.users: list[dict] = []  # the answer to request.users.once
        self._lock = threading.Lock()
        self._arrived = threading.Condition(self._lock)
        self._loop = asyncio.new_event_loop()
        threading.Thread(target=self._loop.run_forever, daemon=True).start()
        self._connections: set = set()
        self._listening: set = set()
        self._watching: set = set()  # sent request.users.start
        self._speaking: dict = {}  # connection -> text being said
        self.port = port
        self._call(self._serve())

    def _call(self, coro):
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(WAIT_S)

    async def _serve(self) -> None:
        self._server = await serve(self._session, "127.0.0.1", self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    @property
    def url(self) -> str:
        return f"furhat-realtime://127.0.0.1:{self.port}"

    async def _session(self, ws) -> None:
        if ws.request.path != "/v1/events":
            self.errors.append(f"connection to {ws.request.path}, not /v1/events")
            await ws.close(1008)
            return
        self._connections.add(ws)
        pending: asyncio.Queue = asyncio.Queue()
        # Requests are recorded as they arrive and answered in order by another task, so
        # a held request does not stop the ones behind it from being recorded.
        answering = asyncio.get_running_loop().create_task(self._answer_in_order(ws, pending))
        try:
            async for message in ws:
                event = json.loads(message)
                if self._record(event):
                    pending.put_nowait(event)
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            answering.cancel()
            self._connections.discard(ws)
            self._listening.discard(ws)
            self._watching.discard(ws)

    def _record(self, event: dict) -> bool:
        """Record an arrived request; whether it is valid (an invalid one is not answered)."""
        error = self._validate(event)
        with self._lock:
            self.requests.append(event)
            if error:
                self.errors.append(error)
            self._arrived.notify_all()
        return error is None

    async def _answer_in_order(self, ws, pending: asyncio.Queue) -> None:
        while True:
            await self._on_request(ws, await pending.get())

    async def _on_request(self, ws, event: dict) -> None:
        kind = event.get("type")
        if kind != "request.auth" and not self.released.is_set():
            await asyncio.to_thread(self.released.wait, WAIT_S)
        rid = {"request_id": event["request_id"]} if "request_id" in event else {}
        if kind == "request.auth" and self.answer_auth:
            access = self.auth_key is None or event.get("key") == self.auth_key
            await self._send(ws, "response.auth", access=access, scope="full", **rid)
        elif kind == "request.speak.text" and not self.refuse_speech:
            await self._send(ws, "response.speak.start", text=event["text"], gen_time=5)
            self._speaking[ws] = event["text"]
            if not self.hold_speech:
                await self._end_speech(ws, aborted=False)
        elif kind == "request.speak.stop":
            await self._end_speech(ws, aborted=True)
        elif kind == "request.listen.start":
            self._listening.add(ws)
            await self._send(ws, "response.listen.start")
        elif kind == "request.listen.stop" and ws in self._listening:
            self._listening.discard(ws)
            await self._send(ws, "response.listen.end", cause="stopped")
        elif kind == "request.users.start":
            self._watching.add(ws)
        elif kind == "request.users.once":
            await self._send(ws, "response.users.data", users=self.users, **rid)
        elif kind == "request.users.stop":
            self._watching.discard(ws)
        elif kind in ("request.voice.config", "request.voice.status"):
            await self._send(
                ws,
                "response.voice.status",
                voice_id="fake-voice",
                language=event.get("language", "en-US"),
                **rid,
            )

    def _validate(self, event: dict) -> str | None:
        kind = event.get("type")
        if kind not in REALTIME_SPEC:
            return f"unknown request type {kind!r}"
        allowed, required = REALTIME_SPEC[kind]
        extra = set(event) - allowed - {"type", "request_id"}
        missing = [name for name in required if name not in event]
        if extra or missing:
            return f"{kind}: extra fields {sorted(extra)}, missing {missing}"
        if kind == "request.led.set" and not str(event["color"]).startswith("#"):
            return f"{kind}: color {event['color']!r} is not #RRGGBB"
        return None

    async def _send(self, ws, kind: str, **fields) -> None:
        try:
            await ws.send(json.dumps({"type": kind, **fields}))
        except websockets.exceptions.ConnectionClosed:
            pass

    async def _end_speech(self, ws, aborted: bool) -> None:
        if ws in self._speaking:
            text = self._speaking.pop(ws)
            await self._send(ws, "response.speak.end", text=text, aborted=aborted)

    @staticmethod
    async def _until(ready, timeout: float = WAIT_S / 2) -> None:
        deadline = time.monotonic() + timeout
        while not ready() and time.monotonic() < deadline:
            await asyncio.sleep(0.005)

    # -- what a test does ---------------------------------------------------
    def user_says(self, words: str) -> None:
        """Every listening connection hears ``words`` (hear.start, hear.end, listen.end).

        Waits until a connection listens (the request may still be on its way).
        """

        async def say():
            await self._until(lambda: self._listening)
            for ws in list(self._listening):
                await self._send(ws, "response.hear.start")
                await self._send(ws, "response.hear.end", text=words)
                await self._send(ws, "response.listen.end", cause="speech_end")
                self._listening.discard(ws)

        self._call(say())

    def silence(self) -> None:
        """Every listening connection times out (``cause: silence_timeout``)."""

        async def quiet():
            await self._until(lambda: self._listening)
            for ws in list(self._listening):
                await self._send(ws, "response.listen.end", cause="silence_timeout")
                self._listening.discard(ws)

        self._call(quiet())

    def finish_speech(self) -> None:
        """End the speech going on (waiting until one has started)."""

        async def finish():
            await self._until(lambda: self._speaking)
            for ws in list(self._speaking):
                await self._end_speech(ws, aborted=False)

        self._call(finish())

    def hold(self) -> None:
        """From now on every request but auth waits for :meth:`release`."""
        self.released.clear()

    def release(self) -> None:
        self.released.set()

    def set_users(self, users: list[dict]) -> None:
        """``response.users.data`` to every connection that sent ``request.users.start``."""

        async def push():
            for ws in list(self._watching):
                await self._send(ws, "response.users.data", users=users)

        self._call(push())

    def wait_for(self, kind: str, count: int = 1, timeout: float = WAIT_S) -> list[dict]:
        with self._arrived:
            self._arrived.wait_for(
                lambda: len([r for r in self.requests if r["type"] == kind]) >= count, timeout
            )
            return [r for r in self.requests if r["type"] == kind]

    def kinds(self) -> list[str]:
        with self._lock:
            return [r["type"] for r in self.requests]

    def received(self) -> list[dict]:
        """Every request so far, in arrival order (a copy)."""
        with self._lock:
            return list(self.requests)

    def drop(self) -> None:
        """Every connection drops abruptly and the port stops listening."""

        async def down():
            self._server.close()
            for ws in list(self._connections):
                ws.transport.abort()
            await self._server.wait_closed()

        self._call(down())

    def restart(self) -> None:
        self._call(self._serve())

    def close(self) -> None:
        if not self._loop.is_running():
            return

        async def down():
            self._server.close()
            for ws in list(self._connections):
                ws.transport.abort()
            # the server's closing task must end before the loop stops (else: "Task was
            # destroyed but it is pending" at exit)
            try:
                await asyncio.wait_for(self._server.wait_closed(), 2.0)
            except TimeoutError:
                pass

        self.released.set()  # a held request would keep its connection's handler alive
        self._call(down())
        self._loop.call_soon_threadsafe(self._loop.stop)
