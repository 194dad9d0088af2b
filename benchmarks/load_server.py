"""Load, crash and hostile runs of ``sayhi serve`` against a real uvicorn process on loopback.

Usage::

    python benchmarks/load_server.py                  # 50 sessions x 20 utterances, SQLite
    python benchmarks/load_server.py --crash-after 3  # kill -9 the server mid-load, restart
    python benchmarks/load_server.py --hostile --sessions 200 --utterances 5
    python benchmarks/load_server.py --hostile --llm-mode error_echo   # an LLM quoting the prompt
    python benchmarks/load_server.py \
        --database-url postgresql+psycopg://postgres@127.0.0.1:5432/test

Each simulated robot gives consent, reports presence, starts a session,
posts its utterances (German and English, intents and uncovered questions)
one after another, each with a ``client_ref``, and ends the session; all
sessions run concurrently. A write counts as acknowledged when the server
answered 2xx. With ``--crash-after`` the server is killed with SIGKILL while
the load runs and restarted on the same database; robots retry
unacknowledged requests with the same ``client_ref``.

``--hostile`` adds what a hostile but fair world does: an LLM stand-in that
hangs (the Ollama-protocol server of ``tests/server/ollama_standin.py``, in
its own process; every uncovered question waits for the LLM deadline),
``--events`` events per utterance with ``client_ref`` (timing decisions,
commits, latency, as the live loop sends them), bad inputs mixed into the
load (JSON nested 100 deep, a 70 KB body, ``present: "yes"``, a NUL in a
text, a wrong key: each must get its 4xx and store nothing), and clients
trickling request bodies one byte every 0.25 s over raw sockets (each must
be cut off with 408). The inputs of the second review (issue 20) are mixed in
too: a 400-digit number, ``t: 1e300`` and ``scores.wait: 10**400`` in event
data, crafted cursors (``[10**30]``, ``[2**63]``, a session id ``"\\udc00"``
or ``"\\u0000"``), ``/view/api/sessions?date=9999-12-31``, a reused
``client_ref`` with other data (409), a view cookie after its logout (401),
and a second buzzer press before a session that ends with ``user_left``
(the next person must get ``remind_consent`` and 409, never a session).
After the load, 2,000 ``/presence`` calls with new station ids, then the
size of the view's snapshot; then the flood: ``--flood`` robots (30) posting
2,000-character questions for ``--flood-seconds``, ignoring ``Retry-After``.
A separate process probes ``GET /health`` every 20 ms during the run; its
p99 during the flood is reported on its own (target: 100 ms). A 503 with
``Retry-After`` (every LLM or matching slot taken) is waited out and retried
by the robots of the load, and counted apart from other 5xx answers.

At the end the database itself is read (not the API): lost and duplicated
rows must be 0, refused inputs must have stored nothing, and the server log
must hold none of the visitors' words (exit status 1 otherwise). Baseline:
``GET /health`` at the same concurrency before the load, in the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np

ROBOT_KEY = "load-robot-key-0123456789"
ADMIN_KEY = "load-admin-key-0123456789"
PHRASES = [
    ("Wann habt ihr heute geöffnet?", "de"), ("What does a ticket cost?", "en"),
    ("Wo sind die Toiletten?", "de"), ("Is there a cafe?", "en"),
    ("Erzähl mir etwas über Quantenphysik", "de"), ("Who are you?", "en"),
    ("Gibt es Führungen?", "de"), ("Tell me a joke about physicists", "en"),
    ("Wo ist die Garderobe?", "de"), ("Where is the exit?", "en"),
]  # fmt: skip
EVENT_TYPES = ("timing_decision", "commit", "latency")
#: The flood's question: 2,000 characters the knowledge base does not cover (needs the LLM).
FLOOD_TEXT = ("Erzähl mir bitte ganz ausführlich von der Geschichte der Quantenphysik, "
              "Flutfrage " * 30)[:2000].strip()  # fmt: skip
GHOST_STATIONS = 2000  # /presence calls with new station ids after the load
ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src"
STANDIN = ROOT / "tests" / "server" / "ollama_standin.py"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """A ``sayhi serve`` child process (uvicorn) that can be killed and restarted."""

    def __init__(self, database_url: str, data_dir: Path, port: int, log: Path, extra: list):
        self.args = [
            sys.executable, "-c", "import sys; from sayhi.cli import main; sys.exit(main())",
            "serve", "--port", str(port), "--database-url", database_url,
            "--data-dir", str(data_dir), "--log-level", "warning", *extra,
        ]  # fmt: skip
        self.url = f"http://127.0.0.1:{port}"
        self.log = log
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 60.0) -> float:
        env = {**os.environ, "SAYHI_ROBOT_KEY": ROBOT_KEY, "SAYHI_ADMIN_KEY": ADMIN_KEY}
        env["PYTHONPATH"] = os.pathsep.join([str(SRC), env.get("PYTHONPATH", "")])
        start = time.perf_counter()
        with self.log.open("ab") as log:
            self.proc = subprocess.Popen(self.args, env=env, stdout=log, stderr=log)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise SystemExit(f"server exited with {self.proc.returncode}; see {self.log}")
            try:
                if httpx.get(self.url + "/ready", timeout=1).status_code == 200:
                    return time.perf_counter() - start
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        raise SystemExit(f"server not ready after {timeout} s; see {self.log}")

    def kill(self) -> None:
        os.kill(self.proc.pid, signal.SIGKILL)  # a crash, not a shutdown
        self.proc.wait()

    def stop(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            self.proc.wait(timeout=30)


@dataclass
class Tally:
    """Answers the load received, over all robots."""

    busy_503: int = 0  # every LLM slot taken: Retry-After waited out, retried
    other_5xx: int = 0
    cut_408: int = 0  # a well-formed request whose body the server did not get in time
    retries: int = 0  # after a transport error or a 5xx
    bad_sent: int = 0
    bad_unexpected: list = field(default_factory=list)  # (what, status) not as expected
    trickled: int = 0
    trickle_cut: list = field(default_factory=list)  # seconds until the 408 arrived
    trickle_wrong: int = 0
    outlived_end: int = 0  # a session (or decide) from a consent that outlived /end


class Robot:
    """One simulated robot: its session, its acknowledged writes, its latencies."""

    def __init__(self, k: int, utterances: int, events: int):
        self.station = f"load-{k}"
        self.k = k
        self.n = utterances
        self.n_events = events
        self.session_id: str | None = None
        self.acked: dict[str, tuple[int, int]] = {}  # client_ref -> (utterance id, reply id)
        self.acked_events: dict[str, int] = {}  # client_ref -> event id
        self.latencies: list[float] = []
        self.event_latencies: list[float] = []


async def _retrying(client: httpx.AsyncClient, tally: Tally, method: str, url: str, **kw):
    """Send until a 2xx/4xx answer arrives (the server may be down or busy for a while)."""
    while True:
        try:
            r = await client.request(method, url, **kw)
            if r.status_code == 408:  # nothing was processed: send it again
                tally.cut_408 += 1
                continue
            if r.status_code < 500:
                return r
            if r.status_code == 503 and "Retry-After" in r.headers:
                tally.busy_503 += 1
                await asyncio.sleep(float(r.headers["Retry-After"]))
                continue
            tally.other_5xx += 1
        except httpx.TransportError:
            pass
        tally.retries += 1
        await asyncio.sleep(0.2)


async def _bad_inputs(client: httpx.AsyncClient, robot: Robot, tally: Tally) -> None:
    """Inputs that must be refused with their 4xx and store nothing."""
    h = {"X-API-Key": ROBOT_KEY}
    deep = b'{"type": "hostile_deep", "data": {"a": ' + b"[" * 100 + b"]" * 100 + b"}}"
    sid = robot.session_id
    cases = [
        ("deep JSON", 422, "POST", f"/sessions/{sid}/events",
         {"content": deep, "headers": {**h, "Content-Type": "application/json"}}),
        ("70 KB body", 413, "POST", f"/sessions/{sid}/events",
         {"json": {"type": "hostile_big", "data": {"x": "y" * 70_000}}, "headers": h}),
        ('present: "yes"', 422, "POST", "/presence",
         {"json": {"station_id": robot.station, "present": "yes"}, "headers": h}),
        ("NUL in a text", 422, "POST", f"/sessions/{sid}/utterances",
         {"json": {"speaker": "user", "text": "hostile\u0000nul"}, "headers": h}),
        ("wrong key", 401, "POST", f"/sessions/{sid}/events",
         {"json": {"type": "hostile_key"}, "headers": {"X-API-Key": "wrong-key-0123456789"}}),
    ]  # fmt: skip
    for what, expected, method, url, kw in cases + _review_cases(robot):
        tally.bad_sent += 1
        r = await _retrying(client, tally, method, url, **kw)
        if r.status_code != expected:
            tally.bad_unexpected.append((what, r.status_code))


def _cursor(key: list) -> str:
    """A cursor token as the server makes them (urlsafe base64 of a JSON array), any content."""
    return base64.urlsafe_b64encode(json.dumps(key).encode()).decode().rstrip("=")


def _review_cases(robot: Robot) -> list:
    """The second review's inputs (issue 20): each must get its 4xx and store nothing."""
    h, a = {"X-API-Key": ROBOT_KEY}, {"X-API-Key": ADMIN_KEY}
    ev, utt = f"/sessions/{robot.session_id}/events", f"/sessions/{robot.session_id}/utterances"
    when = "2026-12-17T10:00:00+00:00"
    return [
        ("400-digit number", 422, "POST", ev,
         {"json": {"type": "hostile_digits", "data": {"t": int("9" * 400)}}, "headers": h}),
        ("t: 1e300", 422, "POST", ev,
         {"json": {"type": "hostile_commit", "data": {"t": 1e300}}, "headers": h}),
        ("scores.wait: 10**400", 422, "POST", ev,
         {"json": {"type": "hostile_scores", "data": {"scores": {"wait": 10**400}}},
          "headers": h}),
        ("cursor [10**30]", 422, "GET", ev, {"params": {"cursor": _cursor([10**30])}, "headers": h}),
        ("cursor [2**63]", 422, "GET", utt, {"params": {"cursor": _cursor([2**63])}, "headers": h}),
        ("session cursor \\udc00", 422, "GET", "/sessions",
         {"params": {"cursor": _cursor([when, "\udc00"])}, "headers": a}),
        ("session cursor \\u0000", 422, "GET", "/sessions",
         {"params": {"cursor": _cursor([when, "\u0000"])}, "headers": a}),
        ("view date 9999-12-31", 422, "GET", "/view/api/sessions",
         {"params": {"date": "9999-12-31"}, "headers": a}),
    ]  # fmt: skip


async def _reused_ref(client: httpx.AsyncClient, robot: Robot, tally: Tally) -> None:
    """An event, then the same client_ref with other data (true for 1): must be 409."""
    h, url = {"X-API-Key": ROBOT_KEY}, f"/sessions/{robot.session_id}/events"
    ref = f"r{robot.k}-reused"
    first = await _retrying(client, tally, "POST", url, headers=h,
                            json={"type": "reused_ref", "data": {"a": 1}, "client_ref": ref})  # fmt: skip
    first.raise_for_status()
    robot.acked_events[ref] = first.json()["id"]
    tally.bad_sent += 1
    again = await _retrying(client, tally, "POST", url, headers=h,
                            json={"type": "reused_ref", "data": {"a": True}, "client_ref": ref})  # fmt: skip
    if again.status_code != 409:
        tally.bad_unexpected.append(("reused client_ref, other data", again.status_code))


async def _old_view_cookie(url: str, tally: Tally) -> None:
    """Log in to /view, log out: the old cookie must be refused (401)."""
    async with httpx.AsyncClient(base_url=url, timeout=60, follow_redirects=False) as view:
        login = await view.post("/view/login", data={"key": ADMIN_KEY})
        cookie = login.cookies.get("sayhi_view")
        await view.post("/view/logout")
        view.cookies.clear()
        view.cookies.set("sayhi_view", cookie or "", path="/view")
        tally.bad_sent += 1
        status = (await view.get("/view/api/config")).status_code
    if status != 401:
        tally.bad_unexpected.append(("view cookie after logout", status))


async def _second_press(client: httpx.AsyncClient, robot: Robot, tally: Tally) -> None:
    """Two presses, a session, /end (user_left): the next person must not get a session."""
    h, station = {"X-API-Key": ROBOT_KEY}, {"station_id": f"{robot.station}-b"}
    for _ in range(2):
        await _retrying(client, tally, "POST", "/consent", json=station, headers=h)
    r = await _retrying(client, tally, "POST", "/sessions", json=station, headers=h)
    r.raise_for_status()
    await _retrying(client, tally, "POST", f"/sessions/{r.json()['session_id']}/end",
                    json={"reason": "user_left"}, headers=h)  # fmt: skip
    nxt = await _retrying(client, tally, "POST", "/presence", headers=h,
                          json={**station, "present": True})  # fmt: skip
    started = await _retrying(client, tally, "POST", "/sessions", json=station, headers=h)
    tally.outlived_end += (nxt.json().get("action") != "remind_consent") + (
        started.status_code != 409
    )
    await _retrying(client, tally, "POST", "/presence", json={**station, "present": False},
                    headers=h)  # fmt: skip


async def _run_robot(client: httpx.AsyncClient, robot: Robot, tally: Tally, hostile: bool):
    h = {"X-API-Key": ROBOT_KEY}
    station = {"station_id": robot.station}
    await _retrying(client, tally, "POST", "/consent", json=station, headers=h)
    await _retrying(
        client, tally, "POST", "/presence", json={**station, "present": True}, headers=h
    )
    r = await _retrying(client, tally, "POST", "/sessions", json=station, headers=h)
    if r.status_code == 409:  # the consent was stored, the answer lost: consent again
        await _retrying(client, tally, "POST", "/consent", json=station, headers=h)
        r = await _retrying(client, tally, "POST", "/sessions", json=station, headers=h)
    r.raise_for_status()
    robot.session_id = sid = r.json()["session_id"]
    if hostile:
        await _bad_inputs(client, robot, tally)
        await _reused_ref(client, robot, tally)
        await _old_view_cookie(str(client.base_url), tally)
        await _second_press(client, robot, tally)
    for i in range(robot.n):
        for j in range(robot.n_events):
            ref = f"r{robot.k}-u{i}-e{j}"
            body = {
                "type": EVENT_TYPES[j % len(EVENT_TYPES)],
                "data": {"label": "speak", "p": 0.5 + j / 100, "frame": i * 10 + j},
                "client_ref": ref,
            }
            start = time.perf_counter()
            r = await _retrying(
                client, tally, "POST", f"/sessions/{sid}/events", json=body, headers=h
            )
            r.raise_for_status()
            robot.event_latencies.append(time.perf_counter() - start)
            robot.acked_events[ref] = r.json()["id"]
        text, lang = PHRASES[(robot.k + i) % len(PHRASES)]
        ref = f"r{robot.k}-u{i}"
        body = {"speaker": "user", "text": text, "language": lang, "client_ref": ref}
        start = time.perf_counter()
        r = await _retrying(
            client, tally, "POST", f"/sessions/{sid}/utterances", json=body, headers=h
        )
        r.raise_for_status()
        robot.latencies.append(time.perf_counter() - start)
        data = r.json()
        robot.acked[ref] = (data["utterance"]["id"], data["reply"]["id"])
    r = await _retrying(
        client, tally, "POST", f"/sessions/{sid}/end", json={"reason": "finished"}, headers=h
    )
    if r.status_code not in (200, 409):  # 409: ended before the crash, answer lost
        r.raise_for_status()
    await _retrying(
        client, tally, "POST", "/presence", json={**station, "present": False}, headers=h
    )


async def _trickler(url: str, tally: Tally, stop: asyncio.Event) -> None:
    """Raw-socket clients sending a body one byte every 0.25 s; the server must cut them off."""
    host, port = url.removeprefix("http://").split(":")
    body = b'{"station_id": "trickler-station-with-a-long-name"}'
    while not stop.is_set():
        reader, writer = await asyncio.open_connection(host, int(port))
        head = (
            f"POST /consent HTTP/1.1\r\nHost: {host}\r\nX-API-Key: {ROBOT_KEY}\r\n"
            f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
        )
        writer.write(head.encode())
        tally.trickled += 1
        start = time.perf_counter()
        answer = b""
        for k in range(len(body)):
            try:
                writer.write(body[k : k + 1])
                await writer.drain()
                answer = await asyncio.wait_for(reader.read(4096), timeout=0.25)
            except TimeoutError:
                continue
            except (ConnectionError, OSError):
                break
            break  # an answer or the connection closed
        if answer.startswith(b"HTTP/1.1 408"):
            tally.trickle_cut.append(time.perf_counter() - start)
        else:
            tally.trickle_wrong += 1
        writer.close()


async def _snapshot_bytes(url: str) -> int:
    """Bytes of the first message of the view's event stream (the snapshot), on its own client."""
    async with (
        httpx.AsyncClient(base_url=url, timeout=60) as client,
        client.stream("GET", "/view/stream", headers={"X-API-Key": ADMIN_KEY}) as r,
    ):
        first = b""
        async for piece in r.aiter_bytes():
            first += piece
            if b"\n\n" in first:
                return len(first.split(b"\n\n", 1)[0])
    return -1


async def _ghost_stations(url: str, n: int) -> tuple[int, int, dict]:
    """``n`` /presence calls with new station ids: the snapshot's bytes before and after, answers."""
    h = {"X-API-Key": ROBOT_KEY}
    before, answers = await _snapshot_bytes(url), {}
    async with httpx.AsyncClient(base_url=url, timeout=60) as client:
        for start in range(0, n, 50):
            got = await asyncio.gather(*(
                client.post("/presence", json={"station_id": f"ghost-{k}", "present": True},
                            headers=h)
                for k in range(start, min(n, start + 50))
            ), return_exceptions=True)  # fmt: skip
            for r in got:
                key = type(r).__name__ if isinstance(r, Exception) else str(r.status_code)
                answers[key] = answers.get(key, 0) + 1
    return before, await _snapshot_bytes(url), answers


async def _flood(url: str, n: int, seconds: float) -> dict:
    """``n`` robots posting FLOOD_TEXT for ``seconds``, ignoring Retry-After; answers by status."""
    h = {"X-API-Key": ROBOT_KEY}
    statuses: dict[str, int] = {}
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    async with httpx.AsyncClient(base_url=url, timeout=60, limits=limits) as client:
        sids = []
        for k in range(n):
            station = {"station_id": f"flood-{k}"}
            await client.post("/consent", json=station, headers=h)
            sids.append(
                (await client.post("/sessions", json=station, headers=h)).json()["session_id"]
            )
        began = time.time()
        deadline = time.monotonic() + seconds

        async def robot(sid: str) -> None:
            body = {"speaker": "user", "text": FLOOD_TEXT, "language": "de"}
            while time.monotonic() < deadline:
                try:
                    r = await client.post(f"/sessions/{sid}/utterances", json=body, headers=h)
                    key = str(r.status_code)
                    if key == "503" and "Retry-After" in r.headers:
                        key = "503+Retry-After"
                except httpx.TransportError:
                    key = "transport error"
                statuses[key] = statuses.get(key, 0) + 1

        await asyncio.gather(*(robot(sid) for sid in sids))
    return {"from": began, "to": time.time(), "statuses": statuses}


def _probe(url: str, stop, out) -> None:
    """In its own process: GET /health every 20 ms until ``stop``; send (time, latency) pairs."""
    probes = []
    with httpx.Client(base_url=url, timeout=30) as client:
        while not stop.is_set():
            at, start = time.time(), time.perf_counter()
            try:
                client.get("/health").raise_for_status()
                probes.append((at, time.perf_counter() - start))
            except httpx.HTTPError:
                probes.append((at, float("inf")))
            time.sleep(0.02)
    out.send(probes)


async def _baseline(url: str, concurrency: int, n: int) -> list[float]:
    latencies: list[float] = []
    async with httpx.AsyncClient(base_url=url, timeout=30) as client:

        async def one():
            for _ in range(n // concurrency):
                start = time.perf_counter()
                (await client.get("/health")).raise_for_status()
                latencies.append(time.perf_counter() - start)

        await asyncio.gather(*(one() for _ in range(concurrency)))
    return latencies


async def _load(server: Server, robots: list[Robot], tally: Tally, args) -> dict:
    limits = httpx.Limits(max_connections=len(robots), max_keepalive_connections=len(robots))
    crash = {}
    stop = asyncio.Event()
    async with httpx.AsyncClient(base_url=server.url, timeout=60, limits=limits) as client:
        tasks = [asyncio.create_task(_run_robot(client, r, tally, args.hostile)) for r in robots]
        tricklers = [
            asyncio.create_task(_trickler(server.url, tally, stop))
            for _ in range(args.tricklers if args.hostile else 0)
        ]
        if args.crash_after is not None:
            await asyncio.sleep(args.crash_after)
            acked_before = sum(len(r.acked) for r in robots)
            server.kill()
            crash["acked_before_kill"] = acked_before
            crash["restart_s"] = await asyncio.to_thread(server.start)
        await asyncio.gather(*tasks)
        stop.set()
        await asyncio.gather(*tricklers)
    return crash


def _verify(url: str, robots: list[Robot]) -> dict:
    """Read the database itself: lost, duplicated, and stored-though-refused rows."""
    from sqlalchemy import create_engine, text

    lost = duplicated = rows = 0
    engine = create_engine(url)
    q_utt = text("SELECT id, seq, client_ref, reply_to FROM utterances WHERE session_id = :s")
    q_ev = text("SELECT id, seq, client_ref FROM events WHERE session_id = :s")
    try:
        with engine.connect() as conn:
            for robot in robots:
                stored = conn.execute(q_utt, {"s": robot.session_id}).all()
                events = conn.execute(q_ev, {"s": robot.session_id}).all()
                rows += len(stored) + len(events)
                ids = {u.id for u in stored}
                ev_ids = {e.id for e in events}
                refs = [u.client_ref for u in stored if u.client_ref]
                ev_refs = [e.client_ref for e in events if e.client_ref]
                replies = [u.reply_to for u in stored if u.reply_to is not None]
                duplicated += len(refs) - len(set(refs)) + len(replies) - len(set(replies))
                duplicated += len(ev_refs) - len(set(ev_refs))
                for utt_id, reply_id in robot.acked.values():
                    lost += (utt_id not in ids) + (reply_id not in ids)
                lost += sum(e not in ev_ids for e in robot.acked_events.values())
                # rows nobody acknowledged and nobody retried would also be duplicates
                duplicated += max(0, len(stored) - 2 * len(robot.acked))
                duplicated += max(0, len(events) - len(robot.acked_events))
                for seqs in ([u.seq for u in stored], [e.seq for e in events]):
                    if sorted(seqs) != list(range(1, len(seqs) + 1)):
                        duplicated += 1  # gaps or repeats in the order
            refused = conn.execute(
                text(
                    "SELECT (SELECT count(*) FROM events WHERE type LIKE 'hostile%') + "
                    "(SELECT count(*) FROM utterances WHERE text LIKE 'hostile%') + "
                    "(SELECT count(*) FROM consents WHERE station_id LIKE 'trickler%')"
                )
            ).scalar()
    finally:
        engine.dispose()
    return {"lost": lost, "duplicated": duplicated, "rows": rows, "refused_stored": refused}


def _ms(values) -> np.ndarray:
    return np.array(list(values)) * 1000


def _pct(values: np.ndarray) -> str:
    if len(values) == 0:
        return "none"
    return (
        f"p50 {np.percentile(values, 50):.1f} ms, p99 {np.percentile(values, 99):.1f} ms, "
        f"max {values.max():.1f} ms"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sessions", type=int, default=50)
    parser.add_argument("--utterances", type=int, default=20)
    parser.add_argument("--database-url", default=None, help="default: a fresh SQLite file")
    parser.add_argument("--crash-after", type=float, default=None, help="kill -9 after S seconds")
    parser.add_argument("--hostile", action="store_true", help="hanging LLM, bad inputs, tricklers")
    parser.add_argument("--events", type=int, default=None, help="events per utterance")
    parser.add_argument("--tricklers", type=int, default=8, help="concurrent trickling clients")
    parser.add_argument("--llm-timeout", type=float, default=2.0, help="the server's LLM deadline")
    parser.add_argument(
        "--llm-max-concurrent", type=int, default=None, help="default: the server's"
    )
    parser.add_argument("--llm-mode", default="slow",
                        help="the LLM stand-in's mode (slow: hangs; error_echo: an error quoting "
                        "the prompt; see tests/server/ollama_standin.py)")  # fmt: skip
    parser.add_argument("--flood", type=int, default=30, help="robots of the flood (--hostile)")
    parser.add_argument("--flood-seconds", type=float, default=10.0)
    args = parser.parse_args()
    if args.events is None:
        args.events = 3 if args.hostile else 0

    with tempfile.TemporaryDirectory(prefix="sayhi-load-") as tmp:
        tmp = Path(tmp)
        url = args.database_url or f"sqlite:///{tmp / 'load.db'}"
        schema = None
        if args.database_url and args.database_url.startswith("postgresql"):
            url, schema = _fresh_schema(args.database_url)
        standin = None
        extra = ["--no-llm"]
        if args.hostile:
            standin = subprocess.Popen(
                [sys.executable, str(STANDIN), "--mode", args.llm_mode, "--delay", "3600"],
                stdout=subprocess.PIPE, text=True,
            )  # fmt: skip
            extra = ["--llm-url", standin.stdout.readline().strip(), "--llm-timeout",
                     str(args.llm_timeout)]  # fmt: skip
            if args.llm_max_concurrent:
                extra += ["--llm-max-concurrent", str(args.llm_max_concurrent)]
        server = Server(url, tmp, _free_port(), tmp / "server.log", extra)
        startup = server.start()
        tally = Tally()
        ctx = multiprocessing.get_context("spawn")
        stop, (receive, out) = ctx.Event(), ctx.Pipe(duplex=False)
        prober = ctx.Process(target=_probe, args=(server.url, stop, out), daemon=True)
        try:
            base = asyncio.run(_baseline(server.url, args.sessions, 20 * args.sessions))
            robots = [Robot(k, args.utterances, args.events) for k in range(args.sessions)]
            prober.start()
            time.sleep(5.0)  # the probe's own baseline: the idle server, same process
            load_from, start = time.time(), time.perf_counter()
            crash = asyncio.run(_load(server, robots, tally, args))
            wall = time.perf_counter() - start
            snapshot_bytes, flood = (-1, -1, {}), None
            if args.hostile:
                snapshot_bytes = asyncio.run(_ghost_stations(server.url, GHOST_STATIONS))
                flood = asyncio.run(_flood(server.url, args.flood, args.flood_seconds))
            stop.set()
            probes = receive.recv()
            prober.join(timeout=30)
            result = _verify(url, robots)
        finally:
            server.stop()
            if standin is not None:
                standin.kill()
                standin.wait()
            log = (tmp / "server.log").read_text(errors="replace")
            if schema is not None:
                _drop_schema(args.database_url, schema)

    lat, ev_lat = (
        _ms(x for r in robots for x in r.latencies),
        _ms(x for r in robots for x in r.event_latencies),
    )
    base_ms = _ms(base)
    idle_ms = _ms(lat for at, lat in probes if at < load_from)
    load_to = flood["from"] if flood else float("inf")
    probe_ms = _ms(lat for at, lat in probes if load_from <= at < load_to and lat != float("inf"))
    probe_failed = sum(lat == float("inf") for at, lat in probes if at >= load_from)
    n, n_ev = len(lat), len(ev_lat)
    db = "PostgreSQL" if url.startswith("postgresql") else "SQLite (WAL)"
    mode = "hostile" if args.hostile else "plain"
    print(
        f"sayhi serve load ({mode}): {args.sessions} sessions x {args.utterances} utterances"
        f" (+ {args.events} events each), {db}, one uvicorn process, loopback"
    )
    print(f"  server ready in {startup:.2f} s")
    print(
        f"  acknowledged: {n} utterances + {n_ev} events in {wall:.2f} s -> "
        f"{(n + n_ev) / wall:.1f} requests/s ({n / wall:.1f} utterances/s)"
    )
    print(f"  utterance latency: {_pct(lat)}")
    if n_ev:
        print(f"  event latency: {_pct(ev_lat)}")
    print(
        f"  baseline GET /health before the load: {_pct(base_ms)}; utterance/health p50 "
        f"ratio {np.percentile(lat, 50) / np.percentile(base_ms, 50):.1f}"
    )
    print(
        f"  GET /health probed from its own process every 20 ms: idle server before the load "
        f"{_pct(idle_ms)} ({len(idle_ms)} probes); during the load {_pct(probe_ms)} "
        f"({len(probe_ms)} probes{f'; {probe_failed} failed: server down' if probe_failed else ''})"
    )
    print(
        f"  5xx: {tally.busy_503 + tally.other_5xx} (503 LLM busy with Retry-After, waited out "
        f"and retried: {tally.busy_503}; other 5xx: {tally.other_5xx}); well-formed requests "
        f"cut with 408 and retried: {tally.cut_408}"
    )
    if args.hostile:
        print(
            f"  bad inputs: {tally.bad_sent} sent, {tally.bad_sent - len(tally.bad_unexpected)} "
            f"answered as expected (422/413/409/401) {tally.bad_unexpected[:5] or ''}"
        )
        cut = _ms(tally.trickle_cut)
        print(
            f"  trickling bodies: {tally.trickled} connections, {len(cut)} cut off with 408 "
            f"({_pct(cut)}), {tally.trickle_wrong} not cut"
        )
    flood_ok = True
    if args.hostile:
        flood_ok = _report_review(args, probes, flood, snapshot_bytes, tally)
    if crash:
        print(
            f"  crash: SIGKILL after {args.crash_after:g} s with {crash['acked_before_kill']} "
            f"of {n} utterances acknowledged; restarted in {crash['restart_s']:.2f} s; "
            f"{tally.retries} requests retried"
        )
    phrases = [p for p, _ in PHRASES] + ["hostile", "Flutfrage"]
    leaked = [line for line in log.splitlines() if any(p in line for p in phrases)]
    print(
        f"  rows read back from the database: {result['rows']}; lost: {result['lost']}; "
        f"duplicated: {result['duplicated']}; stored though refused: {result['refused_stored']}; "
        f"server log lines with a visitor's words: {len(leaked)}"
    )
    if "Traceback" in log:
        print("  server log has a traceback:\n" + log[-3000:])
    ok = (
        result["lost"] == 0
        and result["duplicated"] == 0
        and result["refused_stored"] == 0
        and not leaked
        and tally.other_5xx == 0
        and not tally.bad_unexpected
        and tally.trickle_wrong == 0
        and tally.outlived_end == 0
        and flood_ok
        and n == args.sessions * args.utterances
    )
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


def _report_review(args, probes: list, flood: dict, snapshot_bytes: tuple, tally: Tally) -> bool:
    """Print the flood, the snapshot and the consent checks (issue 20); True if on target."""
    statuses = flood["statuses"]
    flood_ms = _ms(
        lat for at, lat in probes if flood["from"] <= at <= flood["to"] and lat != float("inf")
    )
    p99 = float(np.percentile(flood_ms, 99)) if len(flood_ms) else float("inf")
    print(
        f"  flood: {args.flood} robots posting {len(FLOOD_TEXT)}-character questions for "
        f"{args.flood_seconds:g} s, ignoring Retry-After: {sum(statuses.values())} posts, "
        f"answers {dict(sorted(statuses.items()))}"
    )
    print(f"  GET /health during the flood: {_pct(flood_ms)} ({len(flood_ms)} probes; "
          f"target p99 <= 100 ms)")  # fmt: skip
    before, after, ghosts = snapshot_bytes
    print(
        f"  view snapshot: {before / 1024:.1f} KB, after {GHOST_STATIONS} /presence calls with "
        f"new station ids (answers {ghosts}) {after / 1024:.1f} KB "
        f"(+{(after - before) / 1024:.1f} KB); sessions or 'decide' from a consent that "
        f"outlived /end: {tally.outlived_end}"
    )
    bad = set(statuses) - {"201", "503+Retry-After"}
    small = 0 <= after - before < 50 * 1024 and set(ghosts) == {"200"}
    return p99 <= 100 and not bad and small


def _fresh_schema(base: str) -> tuple[str, str]:
    """An empty schema on the PostgreSQL server, so each run starts clean."""
    import uuid

    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    schema = f"load_{uuid.uuid4().hex[:10]}"
    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    engine.dispose()
    url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    return url.render_as_string(hide_password=False), schema


def _drop_schema(base: str, schema: str) -> None:
    from sqlalchemy import create_engine, text

    engine = create_engine(base, isolation_level="AUTOCOMMIT")
    with engine.connect() as conn:
        conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    engine.dispose()


if __name__ == "__main__":
    sys.exit(main())
