"""The HTTP API over TestClient, each test on SQLite and on PostgreSQL."""

from __future__ import annotations

import datetime as dt
import uuid

import pytest
from server_helpers import ADMIN, ROBOT, start_session
from sqlalchemy import create_engine, func, select

from sayhi.server._db import Consent, Event, Session, Utterance


def _count(db_url: str, model) -> int:
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            return conn.scalar(select(func.count()).select_from(model))
    finally:
        engine.dispose()


def _say(client, sid, text, **extra):
    body = {"speaker": "user", "text": text, **extra}
    return client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)


def test_scripted_visitor_end_to_end(make_client, ollama, db_url):
    """Consent -> presence -> session -> German and English -> LLM -> end -> erasure."""
    client = make_client(experiment=True, experiment_seed=3)
    station = "bonn-entrance"
    assert client.post("/presence", json={"station_id": station, "present": True},
                       headers=ROBOT).json()["action"] == "remind_consent"  # fmt: skip
    consent = client.post("/consent", json={"station_id": station}, headers=ROBOT)
    assert consent.status_code == 201
    presence = client.post(
        "/presence", json={"station_id": station, "present": True}, headers=ROBOT
    ).json()
    assert presence["action"] in ("greet", "listen") and presence["condition"]
    session = client.post("/sessions", json={"station_id": station}, headers=ROBOT).json()
    sid = session["session_id"]
    assert uuid.UUID(sid).version == 4
    assert session["condition"] == presence["condition"]
    assert (session["experiment_seed"], session["assignment_index"]) == (3, 0)
    ev = client.post(
        f"/sessions/{sid}/events",
        headers=ROBOT,
        json={"type": "timing_decision", "data": {"label": "speak", "p": 0.8}},
    )
    assert ev.status_code == 201 and ev.json()["seq"] == 1
    greet = client.post(
        f"/sessions/{sid}/utterances",
        headers=ROBOT,
        json={"speaker": "robot", "text": "Hallo, ich bin Mira!"},
    )
    assert greet.status_code == 201 and greet.json()["answer"] is None

    de = _say(client, sid, "Wann hat das Museum geöffnet?", language="de", asr_confidence=0.91)
    assert de.status_code == 201
    assert de.json()["answer"]["source"] == "intent"
    assert de.json()["answer"]["intent"] == "opening_hours"
    assert "dienstags" in de.json()["answer"]["text"]
    en = _say(client, sid, "Where are the toilets?")
    assert en.json()["answer"]["intent"] == "toilets" and en.json()["answer"]["language"] == "en"
    assert "downstairs" in en.json()["answer"]["text"]

    llm = _say(client, sid, "Erzähl mir etwas über Quantenphysik").json()["answer"]
    assert llm["source"] == "llm" and llm["intent"] is None
    assert llm["text"] == "Mira here. The first sentence."  # two sentences enforced
    sent = ollama.requests[-1]["messages"]
    assert sent[0]["role"] == "system" and "robot named mira" in sent[0]["content"]
    history = [m["content"] for m in sent[1:]]
    assert history[:2] == ["Hallo, ich bin Mira!", "Wann hat das Museum geöffnet?"]
    assert history[-1] == "Erzähl mir etwas über Quantenphysik"

    rows = client.get(f"/sessions/{sid}/utterances", headers=ROBOT).json()
    assert [r["seq"] for r in rows] == list(range(1, 8))
    assert [r["speaker"] for r in rows] == [
        "robot",
        "user",
        "robot",
        "user",
        "robot",
        "user",
        "robot",
    ]
    answers = [r for r in rows if r["reply_to"] is not None]
    assert [a["source"] for a in answers] == ["intent", "intent", "llm"]
    assert all(a["latency_ms"] is not None and a["latency_ms"] >= 0 for a in answers)
    assert answers[0]["score"] >= 0.45 and answers[0]["intent"] == "opening_hours"
    assert rows[1]["asr_confidence"] == 0.91 and rows[1]["language"] == "de"

    end = client.post(f"/sessions/{sid}/end", json={"reason": "user_left"}, headers=ROBOT)
    assert end.status_code == 200 and end.json()["end_reason"] == "user_left"
    assert (end.json()["utterances"], end.json()["events"]) == (7, 1)
    got = client.get(f"/sessions/{sid}", headers=ADMIN).json()
    assert (got["utterances"], got["events"]) == (7, 1)

    erased = client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN)
    assert erased.json()["deleted"] == {
        "sessions": 1,
        "utterances": 7,
        "events": 1,
        "consents": 1,
        "media_files": 0,
    }
    assert client.get(f"/sessions/{sid}", headers=ADMIN).status_code == 404
    for model in (Session, Utterance, Event, Consent):
        assert _count(db_url, model) == 0
    audit = client.get("/admin/audit", headers=ADMIN).json()
    assert audit[0]["action"] == "erase"
    assert audit[0]["detail"] == {"deleted": erased.json()["deleted"]}  # counts only


def test_nothing_is_stored_before_consent(client, db_url):
    assert client.post("/presence", json={"station_id": "s", "present": True},
                       headers=ROBOT).json() == {"action": "remind_consent", "consent_id": None,
                                                 "condition": None}  # fmt: skip
    r = client.post("/sessions", json={"station_id": "s"}, headers=ROBOT)
    assert r.status_code == 409
    assert (
        "no consent at station 's'" in r.json()["detail"] and "POST /consent" in r.json()["detail"]
    )
    for model in (Session, Utterance, Event, Consent):
        assert _count(db_url, model) == 0


def test_a_consent_serves_one_session_and_belongs_to_its_station(client):
    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
    assert client.post("/sessions", json={"station_id": "b"}, headers=ROBOT).status_code == 409
    assert client.post("/sessions", json={"station_id": "a"}, headers=ROBOT).status_code == 201
    assert client.post("/sessions", json={"station_id": "a"}, headers=ROBOT).status_code == 409


def test_an_expired_consent_no_longer_starts_a_session(make_client):
    import time

    client = make_client(consent_ttl_s=0.2)
    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
    time.sleep(0.3)
    assert client.post("/sessions", json={"station_id": "a"}, headers=ROBOT).status_code == 409


def test_experiment_conditions_are_block_balanced_and_recorded(make_client):
    from sayhi.server import assign_condition

    client = make_client(experiment=True, experiment_seed=11, block_size=4)
    got = []
    for k in range(8):
        sid = start_session(client, f"st-{k}")
        got.append(client.get(f"/sessions/{sid}", headers=ROBOT).json())
    assert [s["assignment_index"] for s in got] == list(range(8))
    assert [s["condition"] for s in got] == [assign_condition(11, i, 4) for i in range(8)]
    stats = client.get("/admin/stats", headers=ADMIN).json()
    assert stats["conditions"] == {"greet_first": 4, "listen_first": 4}


def test_without_the_experiment_the_robot_decides(client):
    client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
    r = client.post("/presence", json={"station_id": "a", "present": True}, headers=ROBOT).json()
    assert r["action"] == "decide" and r["condition"] is None
    assert client.post("/presence", json={"station_id": "a", "present": False},
                       headers=ROBOT).json()["action"] == "idle"  # fmt: skip


@pytest.mark.parametrize("mode", ["slow", "malformed", "http500"])
def test_a_slow_or_broken_llm_gets_the_polite_answer_and_the_session_goes_on(
    make_client, ollama, mode
):
    client = make_client(llm_timeout_s=0.5)
    ollama.mode, ollama.delay_s = mode, 8.0
    sid = start_session(client)
    r = _say(client, sid, "Explain quantum entanglement to me")
    assert r.status_code == 201
    answer = r.json()["answer"]
    assert answer["source"] == "fallback"
    assert answer["text"].startswith("Sorry, I don't have an answer")
    # cut at the 0.5 s timeout, not after the LLM's 8 s (wide slack for a loaded machine)
    assert answer["latency_ms"] < 6000
    ollama.mode = "ok"
    assert _say(client, sid, "Wann habt ihr offen?").json()["answer"]["source"] == "intent"


def test_an_llm_that_is_down_gets_the_polite_answer_in_german(make_client):
    client = make_client(llm_url="http://127.0.0.1:9")  # discard port: connection refused
    sid = start_session(client)
    answer = _say(client, sid, "Erzähl mir bitte etwas über die Geschichte").json()["answer"]
    assert answer["source"] == "fallback" and answer["text"].startswith("Entschuldigung")


def test_unknown_session_ids_get_404(client):
    sid = str(uuid.uuid4())
    for r in (
        client.get(f"/sessions/{sid}", headers=ROBOT),
        client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT),
        _say(client, sid, "hallo"),
        client.post(f"/sessions/{sid}/events", json={"type": "presence"}, headers=ROBOT),
        client.get(f"/sessions/{sid}/utterances", headers=ROBOT),
        client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN),
    ):
        assert r.status_code == 404, r.text
        assert r.json()["detail"] == f"session '{sid}' does not exist"
    r = client.get("/sessions/not-a-uuid", headers=ROBOT)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["path", "session_id"]


def test_ending_twice_and_writing_to_an_ended_session_are_409(client, db_url):
    sid = start_session(client)
    _say(client, sid, "hallo")
    assert client.post(f"/sessions/{sid}/end", json={"reason": "timeout"},
                       headers=ROBOT).status_code == 200  # fmt: skip
    again = client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    assert again.status_code == 409 and "ended at" in again.json()["detail"]
    assert "(timeout)" in again.json()["detail"]
    assert _say(client, sid, "noch da?").status_code == 409
    ev = client.post(f"/sessions/{sid}/events", json={"type": "presence"}, headers=ROBOT)
    assert ev.status_code == 409
    assert client.get(f"/sessions/{sid}", headers=ROBOT).json()["end_reason"] == "timeout"
    assert _count(db_url, Utterance) == 2


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"speaker": "user", "text": ""}, "text"),
        ({"speaker": "user", "text": "   "}, "text"),
        ({"speaker": "user", "text": "x" * 2001}, "text"),
        ({"speaker": "user", "text": 42}, "text"),
        ({"speaker": "visitor", "text": "hi"}, "speaker"),
        ({"speaker": "user", "text": "hi", "asr_confidence": 1.5}, "asr_confidence"),
        ({"speaker": "user", "text": "hi", "asr_confidence": "high"}, "asr_confidence"),
        ({"speaker": "user", "text": "hi", "language": "Deutsch!"}, "language"),
        ({"speaker": "user", "text": "hi", "at": "yesterday"}, "at"),
        ({"speaker": "user", "text": "hi", "at": "1900-01-01T00:00:00Z"}, "at"),
        ({"speaker": "user", "text": "a\u0000b"}, "text"),
        ({"speaker": "user", "text": "hi", "extra": 1}, "extra"),
        ({"text": "hi"}, "speaker"),
    ],
)
def test_bad_utterances_get_422_naming_the_field(client, db_url, body, field):
    sid = start_session(client)
    r = client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)
    assert r.status_code == 422, r.text
    assert field in {p["loc"][-1] for p in r.json()["detail"]}
    assert _count(db_url, Utterance) == 0


def test_invalid_utf8_json_and_huge_bodies_are_refused(client):
    sid = start_session(client)
    url = f"/sessions/{sid}/utterances"
    headers = {**ROBOT, "Content-Type": "application/json"}
    bad = client.post(url, content=b'{"speaker": "user", "text": "caf\xe9"}', headers=headers)
    assert bad.status_code == 400 and "not valid UTF-8" in bad.json()["detail"]
    broken = client.post(url, content=b'{"speaker": "user", "text": ', headers=headers)
    assert broken.status_code == 422
    huge = client.post(url, content=b"{" + b" " * 70_000 + b"}", headers=headers)
    assert huge.status_code == 413 and "larger than 65536 bytes" in huge.json()["detail"]
    nan = client.post(
        f"/sessions/{sid}/events", content=b'{"type": "x", "data": {"p": NaN}}', headers=headers
    )
    assert nan.status_code == 422
    surrogate = client.post(
        url, content=b'{"speaker": "user", "text": "a\\ud800"}', headers=headers
    )
    assert surrogate.status_code == 422
    lone = client.post(
        f"/sessions/{sid}/events",
        content=b'{"type": "x", "data": {"k": "\\udc00"}}',
        headers=headers,
    )
    assert lone.status_code == 422
    assert client.get(url, headers=ROBOT).json() == []


def test_keys_are_separate_and_required(client):
    assert client.post("/consent", json={"station_id": "a"}).status_code == 401
    wrong = client.post("/consent", json={"station_id": "a"}, headers={"X-API-Key": "nope"})
    assert wrong.status_code == 401 and "X-API-Key" in wrong.json()["detail"]
    assert client.post("/consent", json={"station_id": "a"}, headers=ADMIN).status_code == 403
    assert client.get("/admin/stats", headers=ROBOT).status_code == 403
    assert client.post("/admin/purge", json={}, headers=ROBOT).status_code == 403
    assert client.get("/admin/stats", headers=ADMIN).status_code == 200
    assert client.get("/health").json() == {"status": "ok"}


def test_readiness_and_version(client):
    ready = client.get("/ready").json()
    assert ready["ready"] is True and ready["knowledge_base"] == "Deutsches Museum Bonn (starter)"
    assert client.get("/version").json()["schema_revision"] == "0003"


def test_reload_keeps_the_old_knowledge_base_when_the_new_file_is_broken(make_client, tmp_path):
    from sayhi.server import shipped_knowledge_base

    kb = tmp_path / "kb.yaml"
    original = shipped_knowledge_base().read_text(encoding="utf-8")
    kb.write_text(original, encoding="utf-8")
    client = make_client(knowledge_base=kb)
    sid = start_session(client)
    lines = original.splitlines()
    k = next(i for i, line in enumerate(lines) if "id: opening_hours" in line)
    lines[k + 2] = "      de: [Wann habt ihr geöffnet"  # unclosed list
    kb.write_text("\n".join(lines), encoding="utf-8")
    r = client.post("/admin/kb/reload", headers=ADMIN)
    assert r.status_code == 422
    assert "kb.yaml" in r.json()["detail"] and "line" in r.json()["detail"]
    assert (
        _say(client, sid, "Wann habt ihr geöffnet?").json()["answer"]["intent"] == "opening_hours"
    )

    fixed = original.replace("von 10 bis 17 Uhr", "von 9 bis 18 Uhr")
    kb.write_text(fixed, encoding="utf-8")
    ok = client.post("/admin/kb/reload", headers=ADMIN)
    assert ok.status_code == 200 and ok.json()["intents"] == 22
    assert "9 bis 18 Uhr" in _say(client, sid, "Wann habt ihr geöffnet?").json()["answer"]["text"]
    actions = [a["action"] for a in client.get("/admin/audit", headers=ADMIN).json()]
    assert actions[:2] == ["kb_reload", "kb_reload_failed"]


def _age(db_url: str, sid: str, days: float) -> None:
    engine = create_engine(db_url)
    with engine.begin() as conn:
        past = dt.datetime.now(dt.UTC) - dt.timedelta(days=days)
        conn.execute(
            Session.__table__.update()
            .where(Session.id == sid)
            .values(started_at=past, ended_at=past + dt.timedelta(minutes=5))
        )
        conn.execute(
            Consent.__table__.update().where(Consent.session_id == sid).values(given_at=past)
        )
    engine.dispose()


def test_purge_removes_what_is_older_than_the_retention(make_client, db_url):
    client = make_client(retention_days=30)
    old, new = start_session(client, "a"), start_session(client, "b")
    for sid in (old, new):
        _say(client, sid, "hallo")
        client.post(f"/sessions/{sid}/events", json={"type": "presence"}, headers=ROBOT)
    _age(db_url, old, 31)
    r = client.post("/admin/purge", json={}, headers=ADMIN).json()["deleted"]
    assert r == {"sessions": 1, "utterances": 2, "events": 1, "consents": 1, "media_files": 0}
    assert client.get(f"/sessions/{old}", headers=ADMIN).status_code == 404
    assert client.get(f"/sessions/{new}", headers=ADMIN).json()["utterances"] == 2
    audit = client.get("/admin/audit", headers=ADMIN).json()[0]
    assert audit["action"] == "purge" and audit["detail"]["retention_days"] == 30


def test_the_retention_is_enforced_at_start_without_an_admin(make_client, db_url):
    import time

    client = make_client()
    old = start_session(client, "a")
    _say(client, old, "hallo")
    _age(db_url, old, 40)
    restarted = make_client(retention_days=30, purge_every_h=24)  # purges at start, then daily
    for _ in range(100):
        audit = restarted.get("/admin/audit", headers=ADMIN).json()
        if audit:
            break
        time.sleep(0.05)
    assert audit[0]["action"] == "purge" and audit[0]["actor"] == "system"
    assert audit[0]["detail"]["deleted"]["sessions"] == 1
    assert restarted.get(f"/sessions/{old}", headers=ADMIN).status_code == 404


def test_erase_by_time_window_removes_every_row_about_it(client, db_url):
    near, far = start_session(client, "a"), start_session(client, "b")
    _say(client, near, "hallo")
    _say(client, far, "hello")
    _age(db_url, far, 2)
    around = dt.datetime.now(dt.UTC).isoformat()
    r = client.post("/admin/erase", json={"around": around, "minutes": 10}, headers=ADMIN)
    assert r.json()["deleted"] == {
        "sessions": 1,
        "utterances": 2,
        "events": 0,
        "consents": 1,
        "media_files": 0,
    }
    assert client.get(f"/sessions/{near}", headers=ADMIN).status_code == 404
    assert client.get(f"/sessions/{far}", headers=ADMIN).status_code == 200
    bad = client.post("/admin/erase", json={"start": around}, headers=ADMIN)
    assert bad.status_code == 422
    both = client.post("/admin/erase", json={"session_id": far, "around": around}, headers=ADMIN)
    assert both.status_code == 422


def test_list_sessions_filters(client):
    a, b = start_session(client, "a"), start_session(client, "b")
    client.post(f"/sessions/{a}/end", json={"reason": "person_lost"}, headers=ROBOT)
    ids = lambda q: [s["session_id"] for s in client.get(f"/sessions?{q}", headers=ADMIN).json()]  # noqa: E731
    assert ids("station_id=a") == [a]
    assert ids("status=active") == [b]
    assert ids("status=ended&end_reason=person_lost") == [a]
    assert set(ids("")) == {a, b}
    assert ids("started_after=2999-01-01T00:00:00Z") == []
    assert client.get("/sessions?limit=0", headers=ADMIN).status_code == 422
    # found by schemathesis on PostgreSQL: a NUL in the filter was a 503 (DataError)
    assert client.get("/sessions?station_id=a%00b", headers=ADMIN).status_code == 422
    assert client.get("/sessions", headers=ROBOT).status_code == 403  # listing is maintenance


def test_a_retried_utterance_is_stored_once(client, db_url):
    sid = start_session(client)
    first = _say(client, sid, "Wo ist die Garderobe?", client_ref="robot-7")
    again = _say(client, sid, "Wo ist die Garderobe?", client_ref="robot-7")
    assert first.status_code == again.status_code == 201
    assert again.json()["utterance"]["id"] == first.json()["utterance"]["id"]
    assert again.json()["reply"]["id"] == first.json()["reply"]["id"]
    assert again.json()["answer"]["intent"] == "cloakroom"
    assert _count(db_url, Utterance) == 2
    reused = _say(client, sid, "Wo ist der Ausgang?", client_ref="robot-7")
    assert reused.status_code == 409 and "already used" in reused.json()["detail"]
    assert _count(db_url, Utterance) == 2


def test_a_retry_whose_answer_was_lost_is_answered_once(client, db_url):
    sid = start_session(client)
    first = _say(client, sid, "Where is the cloakroom?", client_ref="r-1").json()
    engine = create_engine(db_url)  # the crash came between the two transactions
    with engine.begin() as conn:
        conn.execute(Utterance.__table__.delete().where(Utterance.id == first["reply"]["id"]))
    engine.dispose()
    again = _say(client, sid, "Where is the cloakroom?", client_ref="r-1").json()
    assert again["utterance"]["id"] == first["utterance"]["id"]
    assert (
        again["answer"]["intent"] == "cloakroom"
        and again["reply"]["reply_to"] == again["utterance"]["id"]
    )
    assert _count(db_url, Utterance) == 2


def test_stats_count_answers_by_source(client):
    sid = start_session(client)
    _say(client, sid, "Wann habt ihr offen?")
    _say(client, sid, "What is the meaning of life, the universe and everything?")
    stats = client.get("/admin/stats", headers=ADMIN).json()
    assert stats["sessions"] == 1 and stats["active_sessions"] == 1
    assert stats["utterances"]["user"]["count"] == 2
    assert stats["utterances"]["intent"]["count"] == 1
    assert stats["utterances"]["llm"]["count"] == 1


def test_errors_never_leak_stack_traces_or_sql(make_client, db_url):
    client = make_client()
    sid = start_session(client)
    # Break the database under the running server: the utterances table goes away.
    engine = create_engine(db_url)
    with engine.begin() as conn:
        conn.exec_driver_sql("DROP TABLE utterances")
    engine.dispose()
    r = _say(client, sid, "hallo")
    assert r.status_code == 503
    assert r.json() == {"detail": "the database is unavailable or refused the write; try again"}
    assert "Traceback" not in r.text and "utterances" not in r.text


def test_docs_and_openapi_are_served(client):
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    assert {"/consent", "/sessions", "/sessions/{session_id}/utterances", "/admin/erase"} <= set(
        paths
    )


def test_a_database_lost_at_run_time_is_503_and_not_ready(client):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    service = client.app.state.service
    healthy = service.engine
    dead = create_engine(f"postgresql+psycopg://u:pw@127.0.0.1:{port}/gone")
    service.engine = dead
    service._writer.configure(bind=dead)
    service._reader.configure(bind=dead)
    try:
        ready = client.get("/ready")
        assert ready.status_code == 503 and ready.json()["database"] == "unreachable"
        r = client.post("/consent", json={"station_id": "a"}, headers=ROBOT)
        assert r.status_code == 503
        assert "refused" in r.json()["detail"] and "127.0.0.1" not in r.text and "pw" not in r.text
    finally:
        service.engine = healthy
        service._writer.configure(bind=healthy)
        service._reader.configure(bind=healthy)
        dead.dispose()
    assert client.get("/ready").status_code == 200
