"""The back-end under hostile input, slow dependencies and erasure requests (issue 10).

Each test reproduces one way the landed back-end fell short, on SQLite and on
PostgreSQL where a database is involved; the real client code runs against
the Ollama-protocol stand-in and, where TestClient cannot show it, a real
uvicorn on 127.0.0.1.
"""

from __future__ import annotations

import asyncio
import logging
import os
import socket
import stat
import time
from urllib.parse import urlsplit

import httpx
import pytest
from server_helpers import ADMIN, ROBOT, count_rows, start_session
from sqlalchemy import create_engine, event

from sayhi.server import create_db_engine, load_or_create_keys
from sayhi.server._db import Consent, Event, Utterance

SECRET = "Mein Name ist Erika Mustermann-4711"  # a visitor's words, never to reach a log
UNCOVERED = "Erzähl mir etwas über Quantenphysik"


def _say(client, sid, text, **extra):
    body = {"speaker": "user", "text": text, **extra}
    return client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)


def _nested(levels: int) -> dict:
    data: dict = {"leaf": 1}
    for _ in range(levels - 1):
        data = {"k": data}
    return data


# --- 1. body limits at the edge ------------------------------------------------------


def test_deeply_nested_event_data_is_refused_and_nothing_is_stored(client, db_url):
    sid = start_session(client)
    url = f"/sessions/{sid}/events"
    deep = client.post(url, json={"type": "greeting", "data": _nested(260)}, headers=ROBOT)
    assert deep.status_code == 422
    assert deep.json()["detail"][0]["msg"] == "JSON nested deeper than 32 levels"
    arrays = client.post(
        url, content=b'{"type": "x", "data": {"a": ' + b"[" * 40 + b"]" * 40 + b"}}",
        headers={**ROBOT, "Content-Type": "application/json"},
    )  # fmt: skip
    assert arrays.status_code == 422
    assert count_rows(db_url, Event) == 0
    # brackets inside strings are text, not nesting; the limit itself passes
    text = client.post(url, json={"type": "x", "data": {"s": "[{" * 100}}, headers=ROBOT)
    assert text.status_code == 201
    at_limit = client.post(url, json={"type": "x", "data": _nested(31)}, headers=ROBOT)
    assert at_limit.status_code == 201
    events = client.get(url, headers=ROBOT)
    assert events.status_code == 200 and len(events.json()) == 2


# --- 2. no personal text in the log --------------------------------------------------


def _assert_log_clean(caplog):
    assert caplog.records, "the failure path logged nothing at all"
    assert "Erika" not in caplog.text and "4711" not in caplog.text


def test_a_failed_database_write_logs_no_personal_text(make_client, db_url, caplog):
    client = make_client()
    sid = start_session(client)
    _refuse_inserts(db_url, "utterances")  # the INSERT carrying the text fails
    caplog.set_level(logging.DEBUG)
    assert _say(client, sid, SECRET).status_code == 503
    _assert_log_clean(caplog)
    assert "database error: " in caplog.text


def _refuse_inserts(db_url: str, table: str) -> None:
    engine = create_engine(db_url)
    with engine.begin() as conn:
        if db_url.startswith("sqlite"):
            conn.exec_driver_sql(
                f"CREATE TRIGGER refuse BEFORE INSERT ON {table} "
                "BEGIN SELECT RAISE(ABORT, 'the disk says no'); END"
            )
        else:
            conn.exec_driver_sql(
                "CREATE FUNCTION refuse() RETURNS trigger AS $$ BEGIN "
                "RAISE EXCEPTION 'the disk says no'; END $$ LANGUAGE plpgsql"
            )
            conn.exec_driver_sql(
                f"CREATE TRIGGER refuse BEFORE INSERT ON {table} "
                "FOR EACH ROW EXECUTE FUNCTION refuse()"
            )
    engine.dispose()


def test_an_internal_error_logs_its_type_and_place_but_no_personal_text(
    client, caplog, monkeypatch
):
    sid = start_session(client)
    service = client.app.state.service

    def broken(*args, **kwargs):
        raise ValueError(f"cannot handle {args[2]!r}")  # a message quoting the data

    monkeypatch.setattr(service, "add_event", broken)
    caplog.set_level(logging.DEBUG)
    r = client.post(
        f"/sessions/{sid}/events", json={"type": "x", "data": {"said": SECRET}}, headers=ROBOT
    )
    assert r.status_code == 500 and "logged as" in r.json()["detail"]
    _assert_log_clean(caplog)
    assert "builtins.ValueError (message withheld" in caplog.text
    assert "test_server_hostile.py" in caplog.text  # where it was raised is kept


def test_a_failing_llm_logs_no_personal_text(make_client, ollama, caplog):
    client = make_client()
    ollama.mode = "http500"
    sid = start_session(client)
    caplog.set_level(logging.DEBUG)
    assert _say(client, sid, f"{SECRET}, erzähl mir von Quantenphysik").status_code == 201
    _assert_log_clean(caplog)
    assert "LLM fallback failed" in caplog.text


def test_uvicorns_exception_log_is_redacted_too(client, caplog):
    caplog.set_level(logging.DEBUG)
    try:
        raise RuntimeError(f"Failing row contains ({SECRET})")
    except RuntimeError as exc:
        logging.getLogger("uvicorn.error").error("Exception in ASGI application", exc_info=exc)
    _assert_log_clean(caplog)
    assert "builtins.RuntimeError" in caplog.text


def test_refused_requests_that_carry_personal_text_log_none_of_it(client, caplog):
    sid = start_session(client)
    url = f"/sessions/{sid}/utterances"
    json_headers = {**ROBOT, "Content-Type": "application/json"}
    caplog.set_level(logging.DEBUG)
    answers = [
        _say(client, sid, SECRET, client_ref="c1").status_code,
        _say(client, sid, SECRET + " anders", client_ref="c1").status_code,  # 409 reuse
        _say(client, sid, SECRET, asr_confidence=7).status_code,  # 422
        client.post(
            url,
            content=f'{{"speaker": "user", "text": "{SECRET}\\udc00"}}'.encode(),
            headers=json_headers,
        ).status_code,  # fmt: skip
        client.post(
            url, content=SECRET.encode("latin-1") + b"\xe9", headers=json_headers
        ).status_code,
        client.post(
            url, json={"speaker": "user", "text": SECRET * 2000}, headers=ROBOT
        ).status_code,
        client.post(
            f"/sessions/{sid}/events",
            json={"type": "x", "data": {SECRET: _nested(40)}},
            headers=ROBOT,
        ).status_code,  # fmt: skip
    ]
    assert answers == [201, 409, 422, 422, 400, 413, 422]
    assert "Erika" not in caplog.text and "4711" not in caplog.text


# --- 3. a consent belongs to one presence period -------------------------------------


def test_a_new_person_needs_a_new_press_after_the_consented_one_left(client, db_url):
    def presence(station, present):
        body = {"station_id": station, "present": present}
        return client.post("/presence", json=body, headers=ROBOT).json()["action"]

    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
    client.post("/consent", json={"station_id": "b"}, headers=ROBOT)
    assert presence("a", True) == "decide"  # person A
    assert presence("a", False) == "idle"  # A leaves without a session
    assert presence("a", True) == "remind_consent"  # person B: A's consent is gone
    assert client.post("/sessions", json={"station_id": "a"}, headers=ROBOT).status_code == 409
    assert presence("b", True) == "decide"  # the other station kept its own
    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)  # B presses
    assert presence("a", True) == "decide"
    assert client.post("/sessions", json={"station_id": "a"}, headers=ROBOT).status_code == 201


# --- 4. one deadline for every LLM call ----------------------------------------------


@pytest.mark.parametrize("stream", [True, False])
def test_an_llm_dripping_one_byte_at_a_time_is_cut_at_the_deadline(make_client, ollama, stream):
    client = make_client(llm_timeout_s=1.0, stream=stream)
    ollama.mode, ollama.delay_s = "drip", 0.25
    sid = start_session(client)
    start = time.monotonic()
    r = _say(client, sid, UNCOVERED)
    elapsed = time.monotonic() - start
    assert r.status_code == 201 and r.json()["answer"]["source"] == "fallback"
    assert elapsed < 2.5  # the deadline is 1 s; the whole answer would take ~40 s


# --- 5. a hanging LLM does not starve the API ----------------------------------------


async def _hanging_questions(http: httpx.AsyncClient, n: int) -> tuple[list[str], list]:
    """Start ``n`` sessions, then ask each an uncovered question; the tasks still run."""
    sids = []
    for k in range(n):
        await http.post("/consent", json={"station_id": f"h{k}"}, headers=ROBOT)
        r = await http.post("/sessions", json={"station_id": f"h{k}"}, headers=ROBOT)
        sids.append(r.json()["session_id"])
    body = {"speaker": "user", "text": UNCOVERED}
    tasks = [
        asyncio.create_task(http.post(f"/sessions/{s}/utterances", json=body, headers=ROBOT))
        for s in sids
    ]
    return sids, tasks


async def _until(condition, seconds: float = 10.0) -> None:
    for _ in range(int(seconds / 0.05)):
        if condition():
            return
        await asyncio.sleep(0.05)


def test_health_and_intents_answer_while_many_llm_calls_hang(live_server, ollama):
    ollama.mode, ollama.delay_s = "slow", 30.0  # hangs far past the deadline
    n = 45  # more than the 40 worker threads a blocking client would hold
    base = live_server(llm_timeout_s=6.0, llm_max_concurrent=n)

    async def run():
        limits = httpx.Limits(max_connections=n + 10)
        async with (
            httpx.AsyncClient(base_url=base, timeout=30, limits=limits) as http,
            httpx.AsyncClient(base_url=base, timeout=2.0) as probe,
        ):
            sids, tasks = await _hanging_questions(http, n)
            await _until(lambda: len(ollama.requests) >= n)  # every question waits on the model
            assert len(ollama.requests) == n
            health = [(await probe.get("/health")).status_code for _ in range(20)]
            intent = await probe.post(
                f"/sessions/{sids[0]}/utterances",
                json={"speaker": "user", "text": "Wann habt ihr geöffnet?"},
                headers=ROBOT,
            )
            still_hanging = sum(not t.done() for t in tasks)
            answers = await asyncio.gather(*tasks)
        return health, intent, still_hanging, answers

    health, intent, still_hanging, answers = asyncio.run(run())
    assert health == [200] * 20 and intent.status_code == 201
    assert still_hanging == n  # all of that happened while every LLM call hung
    assert {a.json()["answer"]["source"] for a in answers} == {"fallback"}


def test_a_question_beyond_the_llm_slots_is_503_with_retry_after_and_not_stored(
    live_server, ollama, db_url
):
    ollama.mode, ollama.delay_s = "slow", 30.0
    base = live_server(llm_timeout_s=3.0, llm_max_concurrent=2)

    async def run():
        async with httpx.AsyncClient(base_url=base, timeout=10) as http:
            _, tasks = await _hanging_questions(http, 2)
            await _until(lambda: len(ollama.requests) >= 2)
            await http.post("/consent", json={"station_id": "late"}, headers=ROBOT)
            sid = (await http.post("/sessions", json={"station_id": "late"}, headers=ROBOT)).json()
            body = {"speaker": "user", "text": UNCOVERED, "client_ref": "q1"}
            url = f"/sessions/{sid['session_id']}/utterances"
            busy = await http.post(url, json=body, headers=ROBOT)
            covered = await http.post(
                url, json={"speaker": "user", "text": "Wo sind die Toiletten?"}, headers=ROBOT
            )
            await asyncio.gather(*tasks)
            ollama.mode = "ok"
            retried = await http.post(url, json=body, headers=ROBOT)  # slots free again
        return sid["session_id"], busy, covered, retried

    sid, busy, covered, retried = asyncio.run(run())
    assert busy.status_code == 503 and "nothing was stored" in busy.json()["detail"]
    assert 1 <= int(busy.headers["Retry-After"]) <= 5
    assert covered.status_code == 201 and covered.json()["answer"]["source"] == "intent"
    assert retried.status_code == 201 and retried.json()["answer"]["source"] == "llm"
    assert count_rows(db_url, Utterance, session_id=sid, client_ref="q1") == 1


# --- 6. events are idempotent --------------------------------------------------------


def test_a_retried_event_is_stored_once(client, db_url):
    sid = start_session(client)
    url = f"/sessions/{sid}/events"
    body = {"type": "commit", "data": {"label": "speak", "p": 0.8}, "client_ref": "e-1"}
    first = client.post(url, json=body, headers=ROBOT)
    again = client.post(url, json=body, headers=ROBOT)
    assert first.status_code == again.status_code == 201
    assert again.json() == first.json() and first.json()["client_ref"] == "e-1"
    other = client.post(url, json={**body, "data": {"label": "wait"}}, headers=ROBOT)
    assert other.status_code == 409 and "already used" in other.json()["detail"]
    client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    late = client.post(url, json=body, headers=ROBOT)  # the answer was lost before /end
    assert late.status_code == 201 and late.json()["id"] == first.json()["id"]
    new = client.post(url, json={**body, "client_ref": "e-2"}, headers=ROBOT)
    assert new.status_code == 409  # a new event after the end is still refused
    assert count_rows(db_url, Event) == 1


# --- 7. erasure leaves only a count ---------------------------------------------------


def test_erasure_leaves_only_counts_in_the_audit_log_and_no_bytes_on_disk(client, db_url):
    import datetime as dt

    sid = start_session(client, "a")
    other = start_session(client, "b")
    _say(client, sid, SECRET)
    client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN)
    around = dt.datetime.now(dt.UTC).isoformat()
    client.post("/admin/erase", json={"around": around, "minutes": 5}, headers=ADMIN)
    audit = client.get("/admin/audit", headers=ADMIN).json()
    assert [a["action"] for a in audit] == ["erase", "erase"]
    assert audit[0]["detail"] == {
        "deleted": {"sessions": 1, "utterances": 0, "events": 0, "consents": 1}
    }
    assert set(audit[1]["detail"]) == {"deleted"}
    assert sid not in str(audit) and other not in str(audit)
    if db_url.startswith("sqlite"):
        path = db_url.removeprefix("sqlite:///")
        for name in (path, f"{path}-wal"):
            if os.path.exists(name):
                assert b"Mustermann" not in open(name, "rb").read(), name
        with client.app.state.service.engine.connect() as conn:
            assert conn.exec_driver_sql("PRAGMA secure_delete").scalar() == 1


def test_before_erasure_the_text_is_on_disk(tmp_path):
    # The check above can fail: without the erasure the bytes are there.
    from fastapi.testclient import TestClient
    from server_helpers import make_config

    from sayhi.server import create_app

    path = tmp_path / "sayhi.db"
    with TestClient(create_app(make_config(f"sqlite:///{path}", llm_url=None))) as client:
        _say(client, start_session(client), SECRET)
        found = b"".join(p.read_bytes() for p in tmp_path.iterdir() if p.name.startswith("sayhi"))
    assert b"Mustermann" in found


# --- 8. file modes -------------------------------------------------------------------


def test_a_new_sqlite_database_is_private(tmp_path):
    folder = tmp_path / "new" / "data"
    engine = create_db_engine(f"sqlite:///{folder / 'sayhi.db'}")
    with engine.begin() as conn:
        conn.exec_driver_sql("CREATE TABLE t (x TEXT)")
        conn.exec_driver_sql("INSERT INTO t VALUES ('hallo')")
        names = ["sayhi.db", "sayhi.db-wal", "sayhi.db-shm"]
        modes = {n: stat.S_IMODE((folder / n).stat().st_mode) for n in names}
    engine.dispose()
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert modes == {n: 0o600 for n in names}


def test_an_old_world_readable_database_is_made_private(tmp_path):
    path = tmp_path / "old.db"
    path.touch(mode=0o644)
    os.chmod(path, 0o644)
    create_db_engine(f"sqlite:///{path}").dispose()
    assert stat.S_IMODE(path.stat().st_mode) == 0o600


def test_keys_stay_owner_only_despite_a_leftover_temporary_file(tmp_path):
    leftover = tmp_path / "keys.tmp"
    leftover.touch()
    os.chmod(leftover, 0o666)
    load_or_create_keys(tmp_path / "keys.json")
    assert stat.S_IMODE((tmp_path / "keys.json").stat().st_mode) == 0o600
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".keys.json.")]


# --- 9. every LLM answer is capped ---------------------------------------------------


@pytest.mark.parametrize("stream", [True, False])
def test_a_huge_llm_answer_is_capped(make_client, ollama, stream):
    ollama.answer = " ".join(["x" * 50_000] * 6)  # 300,000 characters, no sentence end
    client = make_client(stream=stream)
    sid = start_session(client)
    r = _say(client, sid, UNCOVERED)
    assert r.status_code == 201
    reply = r.json()["reply"]["text"]
    assert len(reply) <= 600
    stored = client.get(f"/sessions/{sid}/utterances", headers=ROBOT).json()
    assert max(len(u["text"]) for u in stored) <= 600


# --- 10. history of the last N turns, cursor paging ----------------------------------


def test_the_llm_context_reads_only_the_last_turns(make_client, ollama):
    client = make_client(history_turns=3)
    sid = start_session(client)
    for k in range(6):
        client.post(
            f"/sessions/{sid}/utterances",
            json={"speaker": "robot", "text": f"turn {k}"},
            headers=ROBOT,
        )
    statements = []
    engine = client.app.state.service.engine
    listen = lambda conn, cur, stmt, *a: statements.append(stmt)  # noqa: E731
    event.listen(engine, "before_cursor_execute", listen)
    try:
        assert _say(client, sid, UNCOVERED).json()["answer"]["source"] == "llm"
    finally:
        event.remove(engine, "before_cursor_execute", listen)
    sent = [m["content"] for m in ollama.requests[-1]["messages"][1:]]
    assert sent == ["turn 3", "turn 4", "turn 5", UNCOVERED]
    history = [s for s in statements if "utterances.text" in s and "utterances.seq <" in s]
    assert len(history) == 1 and "LIMIT" in history[0] and "DESC" in history[0]


def test_utterances_and_events_page_by_cursor_and_old_clients_get_the_first_page(client):
    sid = start_session(client)
    for k in range(7):
        client.post(f"/sessions/{sid}/events", json={"type": "latency", "data": {"k": k}},
                    headers=ROBOT)  # fmt: skip
        client.post(f"/sessions/{sid}/utterances", json={"speaker": "robot", "text": f"t{k}"},
                    headers=ROBOT)  # fmt: skip
    for kind in ("utterances", "events"):
        url = f"/sessions/{sid}/{kind}"
        whole = client.get(url, headers=ROBOT)
        assert len(whole.json()) == 7 and "X-Next-Cursor" not in whole.headers
        seqs, cursor = [], None
        while True:
            params = {"limit": 3} | ({"cursor": cursor} if cursor else {})
            page = client.get(url, params=params, headers=ROBOT)
            seqs += [row["seq"] for row in page.json()]
            cursor = page.headers.get("X-Next-Cursor")
            if cursor is None:
                break
        assert seqs == list(range(1, 8))
        bad = client.get(url, params={"cursor": "bm90LWEtY3Vyc29y"}, headers=ROBOT)
        assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["query", "cursor"]


def test_sessions_page_by_cursor_newest_first(client):
    made = [start_session(client, f"p{k}") for k in range(5)]
    got, cursor = [], None
    while True:
        params = {"limit": 2} | ({"cursor": cursor} if cursor else {})
        page = client.get("/sessions", params=params, headers=ADMIN)
        assert page.status_code == 200
        got += [s["session_id"] for s in page.json()]
        cursor = page.headers.get("X-Next-Cursor")
        if cursor is None:
            break
    assert got == made[::-1]


# --- 11. purge without a body, strict booleans, trickled bodies ----------------------


def test_purge_without_a_body_uses_the_configured_retention(client):
    r = client.post("/admin/purge", headers=ADMIN)
    assert r.status_code == 200
    assert client.get("/admin/audit", headers=ADMIN).json()[0]["detail"]["retention_days"] == 30


@pytest.mark.parametrize("present", ["yes", "true", 1, 0, None])
def test_presence_takes_only_json_booleans(client, present):
    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
    r = client.post("/presence", json={"station_id": "a", "present": present}, headers=ROBOT)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "present"]


def _raw_request(base: str, body_sent: bytes, declared: int) -> socket.socket:
    host, port = urlsplit(base).hostname, urlsplit(base).port
    sock = socket.create_connection((host, port), timeout=10)
    head = (
        f"POST /consent HTTP/1.1\r\nHost: {host}\r\nX-API-Key: {ROBOT['X-API-Key']}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {declared}\r\n\r\n"
    )
    sock.sendall(head.encode() + body_sent)
    return sock


def _read_all(sock: socket.socket) -> bytes:
    """What the server sent until it closed; a reset ends it too (the bytes read so far
    stand: a byte of ours that reached the closed socket makes the kernel reset it)."""
    data = b""
    try:
        while chunk := sock.recv(4096):  # b"" once the server closed the connection
            data += chunk
    except ConnectionResetError:
        pass
    return data


def test_a_partial_body_is_cut_off_with_408_and_the_connection_closed(live_server, db_url):
    base = live_server(body_timeout_s=1.0)
    start = time.monotonic()
    with _raw_request(base, b'{"station_id": ', declared=100) as sock:
        answer = _read_all(sock)
    assert answer.startswith(b"HTTP/1.1 408")
    assert b"not received within 1 s" in answer
    assert time.monotonic() - start < 5  # closed by the server, not by our 10 s timeout


def test_a_trickled_body_is_cut_off_at_the_deadline_not_per_byte(live_server, db_url):
    base = live_server(body_timeout_s=1.0)
    body = b'{"station_id": "trickle"}'
    start = time.monotonic()
    with _raw_request(base, b"", declared=len(body)) as sock:
        sock.settimeout(0.25)
        answer = b""
        reset = False
        for k in range(len(body)):  # one byte every 0.25 s: 6 s for the whole body
            try:
                sock.sendall(body[k : k + 1])
                answer += sock.recv(4096)
            except TimeoutError:
                continue
            except (BrokenPipeError, ConnectionResetError):
                # A byte sent after the server's 408 and close makes the kernel reset the
                # connection, which can discard the 408 before it was read: cut off all the same.
                reset = True
                break
            if answer:
                break
        if not reset:
            sock.settimeout(10)
            answer += _read_all(sock)
    assert answer.startswith(b"HTTP/1.1 408") or (reset and not answer)
    # cut at the 1 s deadline, long before the 6 s the whole trickle takes (slack for a busy machine)
    assert time.monotonic() - start < 5
    assert count_rows(db_url, Consent) == 0
