"""Talking to the back-end (``sayhi serve``, docs/server.md): the network edge of the live loop.

Two threads, so the 10 fps loop never waits on the network:

- the **control** worker carries out the station's :class:`BackendCall`
  (``POST /presence``, ``POST /consent`` + ``POST /sessions``) and hands back
  a :class:`Reply`; a back-end that is down gives ``ok=False`` (no consent,
  so no session: the safe side);
- the **sender** sends a session's records in order from the session's
  local log (``session.jsonl``, written first) and keeps how many were
  acknowledged in ``sent`` next to it. A back-end that is down is retried
  with back-off; what it missed is on disk and is sent when it is back, also
  after a restart (:meth:`HttpBackend.resume`). Utterances carry their
  ``client_ref`` (the server answers a retry from the stored row), events one
  too (``client_ref`` in the body where the server knows the field, else in
  ``data``), so nothing is lost or doubled. A session the server no longer
  knows (404: erased or purged) is deleted locally as well.
"""

from __future__ import annotations

import itertools
import json
import queue
import shutil
import threading
import time
import uuid
from pathlib import Path

import httpx

from sayhi._atomic import atomic_write_bytes
from sayhi.errors import ConfigError
from sayhi.runtime._machine import BackendCall, Reply
from sayhi.runtime._media import CONTENT_TYPES

__all__ = ["HttpBackend", "LocalBackend", "record_request"]

LOG_FILE = "session.jsonl"
SENT_FILE = "sent"


RECORDING_OFF = {"video": False, "audio": False}


class LocalBackend:
    """No back-end: consent must be ``always``; sessions get a local uuid4.

    ``recording``: what a lab records of each session (``--record-video``);
    the media stay in the session folders (:meth:`upload` keeps them).
    """

    def __init__(self, recording: dict | None = None):
        self._replies: list[Reply] = []
        self.recording = dict(recording or RECORDING_OFF)

    def call(self, call: BackendCall) -> None:
        if call.op == "start_session":
            self._replies.append(Reply("start_session", True, {"session_id": str(uuid.uuid4()),
                                                               "recording": self.recording}))  # fmt: skip

    def upload(self, session_id: str, files: list) -> None:
        pass  # a lab keeps its recordings
        # presence has no one to ask; consent "server" needs a back-end (checked by the CLI)

    def replies(self) -> list[Reply]:
        out, self._replies = self._replies, []
        return out

    def wait(self, timeout_s: float) -> None:
        pass

    def notify(self, session_id: str, live: bool = True) -> None:
        pass

    def close(self, timeout_s: float = 0.0) -> None:
        pass


def record_request(session_id: str, line: dict, *, ref_in_body: bool = True) -> list[tuple]:
    """The requests ``(path, json)`` that send one log line of a session.

    A ``session_end`` line is an event and the end of the session; the
    back-end's own answers, said by the robot, are not sent back to it.
    """
    base = f"/sessions/{session_id}"
    kind, data = line["type"], dict(line["data"])
    if kind == "utterance":
        if data.get("answer"):
            return []  # the back-end's answer: stored there with the question
        body = {k: data[k] for k in ("speaker", "text", "language", "asr_confidence",
                                     "client_ref", "at") if data.get(k) is not None}  # fmt: skip
        return [(base + "/utterances", body)]
    ref = f"{session_id}:e{line['n']}"
    event = {"type": kind, "at": line["at"], "data": data}
    if ref_in_body:
        event["client_ref"] = ref
    else:
        event["data"] = {**data, "client_ref": ref}
    requests = [(base + "/events", event)]
    if kind == "session_end":
        requests.append((base + "/end", {"reason": data["reason"]}))
    return requests


class HttpBackend:
    """The back-end over HTTP (see the module docstring).

    Parameters
    ----------
    url : str
        ``http://HOST:PORT`` of ``sayhi serve``.
    robot_key : str
    station_id : str
    log_root : Path
        The local log folder (one folder per session id).
    timeout_s : float
        Per request.
    notice : callable
        Gets a line for the operator (back-end down, back, records dropped).
    """

    def __init__(self, url: str, robot_key: str, station_id: str, log_root: Path, *,
                 timeout_s: float = 5.0, notice=print):  # fmt: skip
        if not url.startswith(("http://", "https://")):
            raise ConfigError(f"--server must be an http:// or https:// URL, got {url!r}")
        if not robot_key:
            raise ConfigError("--server needs --robot-key (or SAYHI_ROBOT_KEY)")
        self.url, self.station_id, self.log_root = url.rstrip("/"), station_id, Path(log_root)
        self.notice = notice
        self._client = httpx.Client(base_url=self.url, timeout=timeout_s,
                                    headers={"X-API-Key": robot_key})  # fmt: skip
        self._calls: queue.Queue = queue.Queue()
        self._replies: queue.Queue = queue.Queue()
        self._pending: dict[str, bool] = {}  # session id -> live (answers go to the loop)
        self._wake = threading.Condition()
        self._stop = False
        self._dirty = False
        self._ref_in_body = True
        self._batch = True  # plain events go in batches where the server has the route
        self._in_flight = 0  # control calls not yet answered
        self._down = False
        self.sent = 0
        self._uploads: dict[Path, str] = {}  # media file -> session id, in order
        self.uploaded = 0
        self._threads = [threading.Thread(target=self._control, name="backend-control",
                                          daemon=True),
                         threading.Thread(target=self._send_loop, name="backend-sender",
                                          daemon=True)]  # fmt: skip
        for th in self._threads:
            th.start()

    # ------------------------------------------------------------ the loop's side
    def call(self, call: BackendCall) -> None:
        with self._wake:
            self._in_flight += 1
        self._calls.put(call)

    def replies(self) -> list[Reply]:
        out = []
        while True:
            try:
                out.append(self._replies.get_nowait())
            except queue.Empty:
                return out

    def wait(self, timeout_s: float) -> None:
        """Block until a reply is there (or ``timeout_s``): a file run as fast as possible
        sees the back-end answer within a frame, as it would in real time. Not while the
        back-end is known to be down, unless a control call is under way (it answers,
        failing or not): the sender's answers do not come then (the station's own
        timeouts act), and a replay waiting ``timeout_s`` every frame would crawl."""
        if self._down and not self._in_flight:
            return
        try:
            reply = self._replies.get(timeout=timeout_s)
        except queue.Empty:
            return
        self._replies.put(reply)  # order among replies does not matter to the station

    def notify(self, session_id: str, live: bool = True) -> None:
        """A session has new lines in its log; ``live=False`` once it has ended."""
        with self._wake:
            self._pending[session_id] = live
            self._dirty = True
            self._wake.notify_all()

    def upload(self, session_id: str, files: list) -> None:
        """Send a finished session's media (from the recorder's thread; the sender PUTs them)."""
        with self._wake:
            for path in files:
                self._uploads[Path(path)] = session_id
            self._dirty = True
            self._wake.notify_all()

    def resume(self) -> int:
        """Queue every logged session with lines not yet acknowledged, and the media a run
        left unsent; return how many sessions."""
        n = 0
        for folder in sorted(p for p in self.log_root.glob("*") if (p / LOG_FILE).is_file()):
            media = [p for p in sorted(folder.iterdir()) if p.suffix in CONTENT_TYPES]
            if media:
                self.upload(folder.name, media)
        for folder in sorted(p for p in self.log_root.glob("*") if (p / LOG_FILE).is_file()):
            if _count_lines(folder / LOG_FILE) > _sent(folder):
                with self._wake:
                    self._pending.setdefault(folder.name, False)
                    self._dirty = True
                    self._wake.notify_all()
                n += 1
        return n

    def session_exists(self, session_id: str) -> bool | None:
        """Whether the back-end still has a session (None: it could not be asked)."""
        try:
            r = self._client.get(f"/sessions/{session_id}")
        except httpx.HTTPError:
            return None
        return True if r.status_code == 200 else False if r.status_code in (404, 422) else None

    def close(self, timeout_s: float = 10.0) -> None:
        """Send what is left for up to ``timeout_s`` seconds, then stop (the rest stays on disk)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and (self._pending or self._uploads
                                                or not self._calls.empty()):  # fmt: skip
            time.sleep(0.05)
        if self._uploads:
            self.notice(f"{len(self._uploads)} media file(s) not uploaded yet stay in "
                        f"'{self.log_root}'; they are sent at the next start")  # fmt: skip
        if self._pending:
            self.notice(
                f"{len(self._pending)} session(s) with records the back-end has not "
                f"acknowledged stay in '{self.log_root}'; they are sent at the next start"
            )
        self._stop = True
        with self._wake:
            self._wake.notify_all()
        self._calls.put(None)
        for th in self._threads:
            th.join(timeout=2.0)
        self._client.close()

    @property
    def backlog(self) -> int:
        """Sessions with records not yet acknowledged."""
        return len(self._pending)

    # ------------------------------------------------------------------ control
    def _control(self) -> None:
        while not self._stop:
            call = self._calls.get()
            if call is None:
                return
            answer = not (call.op == "presence" and not call.data.get("present"))
            try:
                reply = self._do(call)
                if self._down:
                    self._down = False
                    self.notice(f"back-end {self.url} reachable again")
            except httpx.HTTPError as exc:
                self._say_down(exc)
                reply = Reply(call.op, False, {"detail": str(exc), "unreachable": True})
            if answer:  # nobody waits for "the person has gone"
                self._replies.put(reply)
            with self._wake:
                self._in_flight -= 1

    def _do(self, call: BackendCall) -> Reply:
        station = {"station_id": self.station_id}
        if call.op == "presence":
            r = self._client.post("/presence", json={**station, **call.data})
            return Reply("presence", r.status_code == 200, r.json() if r.status_code == 200 else {})
        if call.data.get("give_consent"):
            self._client.post("/consent", json=station).raise_for_status()
        r = self._client.post("/sessions", json=station)
        if r.status_code != 201:
            return Reply("start_session", False, {"status": r.status_code, "detail": r.text[:200],
                                                  "unreachable": r.status_code >= 500})  # fmt: skip
        body = r.json()
        return Reply("start_session", True, {"session_id": body["session_id"],
                                             "condition": body.get("condition"),
                                             "recording": self.recording()})  # fmt: skip

    def recording(self) -> dict:
        """What the back-end records at this station now: ``{"video": bool, "audio": bool}``.

        Asked at each session's start (after consent); an error, a timeout or
        an answer of another shape is "off".
        """
        try:
            r = self._client.get(f"/stations/{self.station_id}/recording")
            body = r.json() if r.status_code == 200 else {}
        except (httpx.HTTPError, ValueError):
            return dict(RECORDING_OFF)
        if not isinstance(body, dict):
            return dict(RECORDING_OFF)
        return {k: body.get(k) is True for k in ("video", "audio")}

    def _say_down(self, exc) -> None:
        if not self._down:
            self._down = True
            self.notice(f"back-end {self.url} unreachable ({exc.__class__.__name__}); "
                        "records stay on disk and are resent")  # fmt: skip

    # ------------------------------------------------------------------- sender
    def _send_loop(self) -> None:
        offsets: dict[str, tuple[int, int]] = {}  # session -> (lines done, byte offset)
        backoff = 0.5
        while not self._stop:
            with self._wake:
                if not self._dirty:  # new lines, or every 0.5 s for what is left
                    self._wake.wait(0.5)
                self._dirty = False
                sessions = list(self._pending.items())
            try:
                for sid, live in sessions:
                    self._send_session(sid, live, offsets)
                self._send_media()
                backoff = 0.5
            except httpx.HTTPError as exc:
                self._say_down(exc)
                time.sleep(backoff)
                backoff = min(backoff * 2, 2.0)
                self._dirty = True

    def _send_session(self, sid: str, live: bool, offsets: dict) -> None:
        folder = self.log_root / sid
        path = folder / LOG_FILE
        if not path.is_file():
            self._pending.pop(sid, None)
            return
        done, pos = offsets.get(sid) or _skip(path, _sent(folder))
        if done == 0 and (start := _offline_start(path)) and not self._open_offline(sid, start):
            return
        try:
            for lines, size in _chunks(path, pos):
                if not self._send_lines(sid, lines, live):
                    return  # the session was erased on the server
                done, pos = done + len(lines), pos + size
                offsets[sid] = (done, pos)
        finally:  # what was acknowledged, once per pass (a resend is answered from the store)
            if (folder / LOG_FILE).is_file() and offsets.get(sid):
                atomic_write_bytes(folder / SENT_FILE, f"{offsets[sid][0]}\n".encode())
        if self._down:
            self._down = False
            self.notice(f"back-end {self.url} reachable again")
        with self._wake:
            if pos >= path.stat().st_size and not self._pending.get(sid, False):
                self._pending.pop(sid, None)

    def _send_media(self) -> None:
        """PUT each finished media file; deleted here once stored (201) or refused (409).

        A network failure or a 5xx raises (the sender retries with back-off);
        413 (too big) and other refusals are said, and the file is left to
        the retention.
        """
        while self._uploads and not self._stop:
            with self._wake:
                path, sid = next(iter(self._uploads.items()))
            if path.is_file():
                self._put_media(sid, path)
            with self._wake:
                self._uploads.pop(path, None)

    def _put_media(self, sid: str, path: Path) -> None:
        r = self._client.put(f"/sessions/{sid}/media/{path.name}", content=path.read_bytes(),
                             headers={"Content-Type": CONTENT_TYPES[path.suffix]})  # fmt: skip
        if r.status_code >= 500 or r.status_code == 429:
            raise httpx.HTTPStatusError("server error", request=r.request, response=r)
        if r.status_code in (201, 409):  # stored, or refused: either way not kept here
            path.unlink(missing_ok=True)
            self.uploaded += r.status_code == 201
            if r.status_code == 409:
                self.notice(f"session {sid}: the back-end refused {path.name} (no consent or "
                            "recording off at the session's start); deleted")  # fmt: skip
        else:
            self.notice(f"session {sid}: {path.name} not uploaded ({r.status_code}: "
                        f"{r.text[:120]}); kept until the retention deletes it")  # fmt: skip

    def _send_lines(self, sid: str, lines: list[dict], live: bool) -> bool:
        """One line as its requests, or several plain events as one batch."""
        if len(lines) == 1 or not self._batch:
            return all(self._send_line(sid, line, live) for line in lines)
        events = [record_request(sid, line, ref_in_body=self._ref_in_body)[0][1] for line in lines]
        r = self._client.post(f"/sessions/{sid}/events/batch", json={"events": events})
        if r.status_code in (404, 405) and r.json().get("detail") in (
            "Not Found",
            "Method Not Allowed",
        ):
            self._batch = False  # a server without the batch route
            return self._send_lines(sid, lines, live)
        if r.status_code == 422 and "client_ref" in r.text and self._ref_in_body:
            self._ref_in_body = False
            return self._send_lines(sid, lines, live)
        if not self._accepted(sid, r, f"{len(lines)} event records"):
            return False
        self.sent += len(lines)
        return True

    def _send_line(self, sid: str, line: dict, live: bool) -> bool:
        for path, body in record_request(sid, line, ref_in_body=self._ref_in_body):
            r = self._client.post(path, json=body)
            if r.status_code == 422 and "client_ref" in r.text and self._ref_in_body:
                self._ref_in_body = False  # this server has no client_ref on events yet
                return self._send_line(sid, line, live)
            if not self._accepted(sid, r, f"{line['type']} record"):
                return False
            if r.status_code < 300 and path.endswith("/utterances") and live \
                    and body["speaker"] == "user":  # fmt: skip
                self._deliver_answer(r, body["client_ref"])
            self.sent += 1
        return True

    def _open_offline(self, sid: str, data: dict) -> bool:
        """Open at the back-end a session the station opened while it was down (consent
        ``always``: the station gives it, as it does for every session)."""
        body = {"station_id": data["station_id"], "session_id": sid, "started_at": data["at"]}
        r = self._client.post("/sessions", json=body)
        if r.status_code == 409:  # not there yet: the station's consent first
            self._client.post("/consent", json={"station_id": data["station_id"]})
            r = self._client.post("/sessions", json=body)
        if r.status_code >= 500 or r.status_code == 429:
            raise httpx.HTTPStatusError("server error", request=r.request, response=r)
        if r.status_code in (200, 201):
            return True
        self.notice(f"back-end refused to open session {sid}, opened while it was down "
                    f"({r.status_code}: {r.text[:120]}); kept in the local log only")  # fmt: skip
        self._pending.pop(sid, None)
        return False

    def _accepted(self, sid: str, r: httpx.Response, what: str) -> bool:
        """False: the session is gone there (deleted here too); raises on a server error."""
        if r.status_code == 404:
            self.notice(f"session {sid} is gone from the back-end (erased or purged); "
                        "deleting its local recording")  # fmt: skip
            shutil.rmtree(self.log_root / sid, ignore_errors=True)
            self._pending.pop(sid, None)
            return False
        if r.status_code >= 500 or r.status_code == 429:
            raise httpx.HTTPStatusError("server error", request=r.request, response=r)
        if r.status_code >= 400 and r.status_code != 409:  # 409: ended there already (a resend)
            self.notice(f"back-end refused a {what} of session {sid} "
                        f"({r.status_code}: {r.text[:120]}); kept in the local log only")  # fmt: skip
        return True

    def _deliver_answer(self, r: httpx.Response, client_ref: str) -> None:
        answer = (r.json() or {}).get("answer") if r.status_code < 300 else None
        if answer:
            self._replies.put(Reply("answer", True, {"text": answer["text"],
                                                     "intent": answer.get("intent"),
                                                     "language": answer.get("language"),
                                                     "client_ref": client_ref}))  # fmt: skip
        else:
            self._replies.put(Reply("answer", False, {"client_ref": client_ref}))


#: Most records, and bytes of them, in one batch of events.
BATCH_LINES, BATCH_BYTES = 100, 32 * 1024


def _chunks(path: Path, pos: int):
    """``(lines, bytes)`` from ``pos``: runs of plain events together, anything else alone.

    Stops before a line still being written (no newline yet).
    """
    run, size = [], 0
    with path.open("rb") as f:
        f.seek(pos)
        for raw in iter(f.readline, b""):
            if not raw.endswith(b"\n"):
                break
            line = json.loads(raw)
            plain = line["type"] not in ("utterance", "session_start", "session_end")
            if run and (not plain or len(run) >= BATCH_LINES or size + len(raw) > BATCH_BYTES):
                yield run, size
                run, size = [], 0
            if plain:
                run.append(line)
                size += len(raw)
            else:
                yield [line], len(raw)
    if run:
        yield run, size


def _offline_start(path: Path) -> dict | None:
    """The ``session_start`` data of a session the station opened while the back-end was down."""
    with path.open("rb") as f:
        for raw in itertools.islice(f, 5):  # it is among the first lines (after "state")
            line = json.loads(raw) if raw.endswith(b"\n") else {}
            if line.get("type") == "session_start":
                return line["data"] if line["data"].get("offline") else None
    return None


def _detail(r: httpx.Response):
    try:
        body = r.json()
    except ValueError:
        return None
    return body.get("detail") if isinstance(body, dict) else None


def _sent(folder: Path) -> int:
    try:
        return int((folder / SENT_FILE).read_text().strip() or 0)
    except (FileNotFoundError, ValueError):
        return 0


def _count_lines(path: Path) -> int:
    with path.open("rb") as f:
        return sum(1 for raw in f if raw.endswith(b"\n"))


def _skip(path: Path, n: int) -> tuple[int, int]:
    pos = 0
    with path.open("rb") as f:
        for _ in range(n):
            raw = f.readline()
            if not raw:
                break
            pos += len(raw)
    return n, pos
