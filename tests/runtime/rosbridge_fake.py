"""A rosbridge v2 server on 127.0.0.1 for the tests, written from ROSBRIDGE_PROTOCOL.md.

It speaks the JSON protocol's operations a client uses: ``advertise``,
``unadvertise``, ``publish``, ``subscribe``, ``unsubscribe``,
``call_service`` (answers ``/rosapi/get_time`` as rosbridge's rosapi node
does) and ``fragment`` (reassembles a client's fragments; sends its own
messages in fragments of ``fragment_size`` when a subscription asks so), and
answers a refused publish with a ``status`` message of level ``error``.

The fake plays the robot: it ends each ``/tts/say`` with ``/tts/is_speaking``
false (unless ``hold_speech``), and the visitor: :meth:`user_says` publishes
``hri_msgs/LiveSpeech`` on the speech topic. Faults on command: ``refuse``
(a topic's publishes are refused), ``hold`` (answer nothing), ``drop``
(close every connection, refuse new ones), ``restart``.
"""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time

import websockets
from websockets.asyncio.server import serve

SPEECH = "/humans/voices/anonymous_speaker/speech"


class FakeRosbridge:
    """A rosbridge server on a free 127.0.0.1 port; ``url`` is ``rosbridge://127.0.0.1:PORT``."""

    def __init__(self, *, speech_s: float = 0.1):
        self.speech_s = speech_s
        self.published: list[dict] = []  # every publish op received, in order
        self.advertised: dict[str, str] = {}
        self.ops: list[str] = []
        self.refused: set[str] = set()
        self.hold_speech = False
        self.held = False
        self.down = False
        self.fragment_size: int | None = None  # fragment every message sent (else as subscribed)
        self._subs: dict = {}  # websocket -> {topic: fragment_size or None}
        self._lock = threading.Lock()
        self._loop = asyncio.new_event_loop()
        self._ready = threading.Event()
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            self.port = s.getsockname()[1]
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()
        assert self._ready.wait(5)
        self.url = f"rosbridge://127.0.0.1:{self.port}"

    # ------------------------------------------------------------ server
    def _run(self) -> None:
        asyncio.set_event_loop(self._loop)
        self._loop.run_until_complete(self._start())
        self._ready.set()
        self._loop.run_forever()

    async def _start(self) -> None:
        self._server = await serve(self._client, "127.0.0.1", self.port)

    async def _client(self, ws) -> None:
        if self.down:
            await ws.close()
            return
        self._subs[ws] = {}
        fragments: dict[str, dict[int, str]] = {}
        try:
            async for raw in ws:
                message = json.loads(raw)
                if message.get("op") == "fragment":
                    whole = _reassemble(fragments, message)
                    if whole is None:
                        continue
                    message = json.loads(whole)
                if self.held:  # a hung robot: what reaches it is seen, nothing is answered
                    if message.get("op") == "publish":
                        with self._lock:
                            self.published.append(message)
                    continue
                await self._handle(ws, message)
        except websockets.ConnectionClosed:
            pass
        finally:
            self._subs.pop(ws, None)

    async def _handle(self, ws, m: dict) -> None:
        op = m.get("op")
        with self._lock:
            self.ops.append(op)
        if op == "advertise":  # 3.2.1: a topic of another type is an error status
            known = self.advertised.setdefault(m["topic"], m["type"])
            if known != m["type"]:
                await self._status(ws, m, f"topic {m['topic']} already has type {known}")
        elif op == "unadvertise":
            self.advertised.pop(m["topic"], None)
        elif op == "subscribe":
            self._subs[ws][m["topic"]] = m.get("fragment_size")
        elif op == "unsubscribe":
            self._subs[ws].pop(m["topic"], None)
        elif op == "call_service":
            await self._service(ws, m)
        elif op == "publish":
            await self._publish_in(ws, m)

    async def _service(self, ws, m: dict) -> None:
        answer = {"op": "service_response", "service": m["service"], "id": m.get("id")}
        if m["service"] == "/rosapi/get_time":
            now = time.time_ns()
            answer.update(values={"time": {"sec": now // 10**9, "nanosec": now % 10**9}},
                          result=True)  # fmt: skip
        else:
            answer.update(values=f"Service {m['service']} does not exist", result=False)
        await ws.send(json.dumps(answer))

    async def _publish_in(self, ws, m: dict) -> None:
        topic = m["topic"]
        if topic in self.refused or topic not in self.advertised:  # 3.2.3: an error status
            why = "refused" if topic in self.refused else "not advertised"
            await self._status(ws, m, f"publish to {topic}: {why}")
            return
        with self._lock:
            self.published.append(m)
        if topic == "/tts/say" and not self.hold_speech:
            self._loop.call_later(
                self.speech_s, self._send_all, "/tts/is_speaking", {"data": False}
            )
        if topic == "/tts/stop":
            self._send_all("/tts/is_speaking", {"data": False})

    async def _status(self, ws, m: dict, why: str) -> None:
        await ws.send(json.dumps({"op": "status", "level": "error", "id": m.get("id"), "msg": why}))

    def _send_all(self, topic: str, msg: dict) -> None:
        for ws, subs in list(self._subs.items()):
            if topic in subs:
                text = json.dumps({"op": "publish", "topic": topic, "msg": msg})
                size = subs[topic] or self.fragment_size
                for part in _fragments(text, size, f"{topic}:{time.monotonic_ns()}"):
                    self._loop.create_task(ws.send(part))

    # ------------------------------------------------------------ the tests' side
    def publish(self, topic: str, msg: dict) -> None:
        """Publish to the client's subscriptions (thread-safe)."""
        self._loop.call_soon_threadsafe(self._send_all, topic, msg)

    def user_says(self, words: str, topic: str = SPEECH) -> None:
        self.publish(topic, {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
                             "incremental": "", "final": words, "confidence": 0.9,
                             "locale": "de"})  # fmt: skip

    def subscribed(self) -> set[str]:
        return {t for subs in list(self._subs.values()) for t in subs}

    def messages(self, topic: str) -> list[dict]:
        with self._lock:
            return [m["msg"] for m in self.published if m["topic"] == topic]

    def hold(self) -> None:
        self.held = True

    def release(self) -> None:
        self.held = False

    def _close_all(self) -> None:
        for ws in list(self._subs):
            self._loop.create_task(ws.close())

    def drop(self) -> None:
        self.down = True
        self._loop.call_soon_threadsafe(self._close_all)

    def restart(self) -> None:
        self.down = False
        self.held = False

    def close(self) -> None:
        self._loop.call_soon_threadsafe(self._close_all)

        async def stop():
            self._server.close()
            await self._server.wait_closed()

        asyncio.run_coroutine_threadsafe(stop(), self._loop).result(5)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(5)


def _fragments(text: str, size: int | None, fid: str) -> list[str]:
    """A message as the protocol's fragments (``{op: fragment, id, data, num, total}``)."""
    if not size or len(text) <= size:
        return [text]
    parts = [text[i : i + size] for i in range(0, len(text), size)]
    return [json.dumps({"op": "fragment", "id": fid, "data": p, "num": k, "total": len(parts)})
            for k, p in enumerate(parts)]  # fmt: skip


def _reassemble(store: dict, m: dict) -> str | None:
    parts = store.setdefault(m["id"], {})
    parts[int(m["num"])] = m["data"]
    if len(parts) < int(m["total"]):
        return None
    del store[m["id"]]
    return "".join(parts[k] for k in range(len(parts)))
