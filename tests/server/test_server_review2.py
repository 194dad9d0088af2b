"""The back-end under a second hostile review (issue 20): one test (or a few) per defect.

Each test failed on the landed back-end (20f399c) and passes now, on SQLite
and on PostgreSQL where a database is involved. The numbers in the section
headings are the issue's.
"""

from __future__ import annotations

import asyncio
import base64
import datetime as dt
import functools
import json
import logging
import os
import stat
import threading

import pytest
from server_helpers import ADMIN, ROBOT, count_rows, start_session
from sqlalchemy import create_engine, insert

from sayhi.errors import ConfigError
from sayhi.server import OllamaOptions
from sayhi.server._config import PRIVATE_SUBFOLDER, private_folder
from sayhi.server._db import Event, Session, Utterance
from sayhi.server._manager import MATCH_CHARS, DialogueManager, LLMBusy, shipped_knowledge_base
from sayhi.server._view import ViewKeys
from sayhi.server._viewhub import ViewHub, ViewHubOptions

SECRET = "Warum ist der Himmel blau, fragt Erika Mustermann-4711"  # never in a log
VIEWER_KEY = "viewer-key-0123456789"
VIEWER = {"X-API-Key": VIEWER_KEY}


def _event(client, sid, data, type_="timing_decision", **extra):
    body = {"type": type_, "data": data, **extra}
    return client.post(f"/sessions/{sid}/events", json=body, headers=ROBOT)


def _say(client, sid, text, **extra):
    body = {"speaker": "user", "text": text, **extra}
    return client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)


def _token(key) -> str:
    return base64.urlsafe_b64encode(json.dumps(key).encode()).decode().rstrip("=")


# --- 1, 2. numbers that cannot be read back faithfully ------------------------------------


@pytest.mark.parametrize(
    ("data", "where"),
    [
        ({"t": int("9" * 400)}, "data.t"),  # was 500 after the event was stored
        ({"t": 1e300}, "data.t"),  # was 201, then every replay a 500
        ({"scores": {"wait": 10**400}}, "data.scores.wait"),
        ({"pose2d": [[0.5, -(2**60)]]}, "data.pose2d[0][1]"),
    ],
)
def test_event_data_numbers_beyond_2_53_are_422_naming_the_field_and_not_stored(
    client, db_url, data, where
):
    sid = start_session(client)
    for _ in range(2):  # a retry without client_ref stored it again
        r = _event(client, sid, data)
        assert r.status_code == 422, r.text
        (problem,) = r.json()["detail"]
        assert problem["loc"] == ["body", "data"] and where in problem["msg"]
    assert count_rows(db_url, Event) == 0
    assert _event(client, sid, {"t": 2.0**53, "frame": -(2**53)}).status_code == 201


def _store_raw_events(db_url: str, sid: str, datas: list[dict]) -> None:
    # rows as the landed back-end stored them, past the API
    engine = create_engine(db_url)
    now = dt.datetime.now(dt.UTC)
    with engine.begin() as conn:
        for seq, data in enumerate(datas, 1):
            conn.execute(
                insert(Event).values(session_id=sid, seq=seq, type="timing_decision", at=now,
                                     data=data)
            )  # fmt: skip
    engine.dispose()


def test_a_replay_of_stored_rows_with_huge_numbers_is_200_not_500(make_client, db_url):
    view = make_client(viewer_key=VIEWER_KEY, llm_url=None)
    sid = start_session(view)
    _store_raw_events(
        db_url,
        sid,
        [{"t": 1e300, "scores": {"wait": 10**400}}, {"t": 1.0, "scores": {"wait": 0.5}}],
    )
    r = view.get(f"/view/api/sessions/{sid}/replay", headers=VIEWER)
    assert r.status_code == 200, r.text
    decisions = r.json()["timeline"]["decisions"]
    assert decisions["wait"] == [None, 0.5]  # the unusable score is left out, not a 500
    assert decisions["t"][1] == 1.0 and abs(decisions["t"][0]) < 60  # by its wall clock
    assert r.json()["timeline"]["notices"] == [
        "2 stored numbers (t or scores) are not finite numbers in range and are left out"
    ]


# --- 3. an LLM answer holding what no database stores ---------------------------------------


def test_an_llm_answer_with_a_lone_surrogate_or_nul_is_cleaned_and_stored(
    make_client, ollama, db_url
):
    ollama.answer = "Gern\ud800 geschehen.\x00 Bis\x07 bald!"
    client = make_client()
    sid = start_session(client)
    r = _say(client, sid, "Erzähl mir etwas über Quantenphysik")
    assert r.status_code == 201, r.text
    assert r.json()["answer"] == {**r.json()["answer"], "source": "llm"}
    assert r.json()["reply"]["text"] == "Gern geschehen. Bis bald!"
    listed = client.get(f"/sessions/{sid}/utterances", headers=ROBOT)
    assert listed.status_code == 200 and listed.json()[1]["text"] == "Gern geschehen. Bis bald!"
    assert count_rows(db_url, Utterance, session_id=sid) == 2


def test_a_database_failure_is_503_with_retry_after(client, monkeypatch):
    from sqlalchemy.exc import OperationalError

    def down(*args, **kwargs):
        raise OperationalError("SELECT 1", {}, Exception("connection refused"))

    monkeypatch.setattr(client.app.state.service, "give_consent", down)
    r = client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT)
    assert r.status_code == 503 and int(r.headers["Retry-After"]) >= 1


# --- 4. no visitor text in the log, under every LLM failure -----------------------------------


@pytest.mark.parametrize(
    "mode", ["error_echo", "http500_echo", "slow", "malformed", "no_content", "non_string",
             "empty", "no_done", "surrogate", "nul"],
)  # fmt: skip
def test_no_visitor_words_reach_the_log_whatever_the_llm_does(make_client, ollama, caplog, mode):
    if mode in ("surrogate", "nul"):
        ollama.answer = f"{SECRET}\ud800" if mode == "surrogate" else f"{SECRET}\x00"
    else:
        ollama.mode, ollama.delay_s = mode, 3.0
    client = make_client(stream=mode != "no_content")
    sid = start_session(client)
    caplog.set_level(logging.DEBUG)
    r = _say(client, sid, SECRET)
    assert r.status_code == 201, r.text
    log_text = caplog.text
    for word in ("Himmel", "Erika", "4711"):
        assert word not in log_text, (mode, log_text)
    if mode not in ("surrogate", "nul"):
        assert "LLM fallback failed" in log_text  # the failure itself is logged


# --- 5. crafted cursors ------------------------------------------------------------------


@pytest.mark.parametrize("key", [[10**30], [2**63], [2**31], [-1], ["1"], [1.5]])
@pytest.mark.parametrize("kind", ["utterances", "events"])
def test_a_crafted_seq_cursor_is_422(client, key, kind):
    sid = start_session(client)
    r = client.get(f"/sessions/{sid}/{kind}", params={"cursor": _token(key)}, headers=ROBOT)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["query", "cursor"]


@pytest.mark.parametrize(
    "key",
    [
        ["2026-12-17T10:00:00+00:00", "\udc00"],
        ["2026-12-17T10:00:00+00:00", "\u0000"],
        ["2026-12-17T10:00:00+00:00", "not-a-session-id"],
        ["2026-12-17T10:00:00+00:00", 5],
        [5, "0b3c0c2e-7d43-4a53-8d7e-9f1f0c1e2a3b"],
        ["9999-12-31T23:59:59-23:59", "0b3c0c2e-7d43-4a53-8d7e-9f1f0c1e2a3b"],
        ["0001-01-01T00:00:00+00:00", "0b3c0c2e-7d43-4a53-8d7e-9f1f0c1e2a3b"],
    ],
)
def test_a_crafted_sessions_cursor_is_422(client, key):
    r = client.get("/sessions", params={"cursor": _token(key)}, headers=ADMIN)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["query", "cursor"]


def test_a_real_sessions_cursor_still_pages(client):
    for k in range(3):
        start_session(client, f"st-{k}")
    first = client.get("/sessions", params={"limit": 2}, headers=ADMIN)
    rest = client.get("/sessions", params={"limit": 2, "cursor": first.headers["X-Next-Cursor"]},
                      headers=ADMIN)  # fmt: skip
    assert rest.status_code == 200 and len(first.json()) + len(rest.json()) == 3


# --- 6. the view's date filter -----------------------------------------------------------


@pytest.mark.parametrize("day", ["9999-12-31", "0001-01-01", "2200-01-01"])
def test_a_view_date_outside_the_stored_range_is_422(make_client, day):
    view = make_client(viewer_key=VIEWER_KEY, llm_url=None)
    r = view.get("/view/api/sessions", params={"date": day}, headers=VIEWER)
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["query", "date"]
    assert view.get("/view/api/sessions", params={"date": "2199-12-31"},
                    headers=VIEWER).json()["total"] == 0  # fmt: skip


# --- 13. a retried event with other data ------------------------------------------------


@pytest.mark.parametrize(("first", "again"), [(1, True), (0, False), (1, 1.0), ([1], [True])])
def test_the_same_client_ref_with_other_data_is_409(client, db_url, first, again):
    sid = start_session(client)
    assert _event(client, sid, {"a": first}, client_ref="e1").status_code == 201
    r = _event(client, sid, {"a": again}, client_ref="e1")
    assert r.status_code == 409, r.text
    same = _event(client, sid, {"a": first}, client_ref="e1")
    assert same.status_code == 201 and same.json()["data"] == {"a": first}
    assert count_rows(db_url, Event) == 1


# --- 9. a second buzzer press does not outlive the session ------------------------------------


def _presence(client, station, present=True) -> str:
    body = {"station_id": station, "present": present}
    return client.post("/presence", json=body, headers=ROBOT).json()["action"]


def test_a_second_press_before_the_session_ends_with_it(client, db_url):
    client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT)
    sid = start_session(client, "st-1")  # the second press, then the session
    assert client.post(f"/sessions/{sid}/end", json={"reason": "user_left"},
                       headers=ROBOT).status_code == 200  # fmt: skip
    assert _presence(client, "st-1") == "remind_consent"  # the next person
    assert client.post("/sessions", json={"station_id": "st-1"}, headers=ROBOT).status_code == 409
    assert count_rows(db_url, Session) == 1


def test_a_press_during_the_session_ends_with_it_and_other_stations_keep_theirs(client):
    sid = start_session(client, "st-1")
    client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT)  # pressed again
    client.post("/consent", json={"station_id": "st-2"}, headers=ROBOT)
    client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    assert _presence(client, "st-1") == "remind_consent"
    assert _presence(client, "st-2") == "decide"  # another station's visitor is untouched


# --- 7. intent matching off the event loop, bounded, refused before the work ------------------


def test_intent_matching_runs_off_the_event_loop_on_a_bounded_text(client, monkeypatch):
    dialogue = client.app.state.service.dialogue
    seen = []
    real = dialogue._matcher.match

    def spy(text, language=None):
        try:
            asyncio.get_running_loop()
            seen.append(("on the event loop", len(text)))
        except RuntimeError:
            seen.append(("in a thread", len(text)))
        return real(text, language)

    monkeypatch.setattr(dialogue._matcher, "match", spy)
    sid = start_session(client)
    assert _say(client, sid, "Wo sind die Toiletten? " + "bitte " * 300).status_code == 201
    assert seen == [("in a thread", MATCH_CHARS)]


def test_a_question_beyond_the_matching_queue_is_503_before_any_work(client, db_url, monkeypatch):
    dialogue = client.app.state.service.dialogue
    calls = []
    monkeypatch.setattr(dialogue, "plan", lambda *a: calls.append(a))
    monkeypatch.setattr(dialogue.match_gate, "limit", 0)  # the queue is full
    sid = start_session(client)
    r = _say(client, sid, "Wo sind die Toiletten?", client_ref="q1")
    assert r.status_code == 503 and r.headers["Retry-After"] == "1"
    assert "nothing was stored" in r.json()["detail"] and calls == []
    assert count_rows(db_url, Utterance) == 0


def test_matches_wait_for_a_thread_and_the_queue_refuses_beyond_its_length():
    dialogue = DialogueManager(shipped_knowledge_base(), None, "prompt", match_max_concurrent=1,
                               match_max_pending=2)  # fmt: skip
    release, running = threading.Event(), []

    def slow_plan(text, language):
        running.append(text)
        release.wait(5)
        return text

    dialogue.plan = slow_plan

    async def flood():
        tasks = [asyncio.create_task(dialogue.plan_off_loop(f"q{k}", None)) for k in range(2)]
        await asyncio.sleep(0.2)
        with pytest.raises(LLMBusy):
            await dialogue.plan_off_loop("q2", None)
        started = list(running)
        release.set()
        return started, await asyncio.gather(*tasks)

    started, done = asyncio.run(flood())
    assert started == ["q0"] and done == ["q0", "q1"]  # one thread; the third refused at once


# --- 10. view logins --------------------------------------------------------------------


def test_each_view_login_is_a_new_token_and_logout_revokes_it(make_client):
    view = make_client(viewer_key=VIEWER_KEY, llm_url=None)
    cookies = []
    for _ in range(2):
        ok = view.post("/view/login", data={"key": VIEWER_KEY}, follow_redirects=False)
        assert ok.status_code == 303
        cookies.append(ok.cookies["sayhi_view"])
    assert cookies[0] != cookies[1] and VIEWER_KEY not in cookies[0]
    view.cookies.clear()

    def as_(cookie, method="GET", path="/view/api/config"):
        view.cookies.set("sayhi_view", cookie, path="/view")
        try:
            return view.request(method, path, follow_redirects=False).status_code
        finally:
            view.cookies.clear()

    assert [as_(c) for c in cookies] == [200, 200]
    assert as_(cookies[0], "POST", "/view/logout") == 303
    assert [as_(c) for c in cookies] == [401, 200]  # the old cookie is dead, the other lives


def test_a_view_login_expires_and_is_kept_only_hashed():
    now = [1000.0]
    keys = ViewKeys({"viewer": VIEWER_KEY}, login_ttl_s=60, max_logins=3, clock=lambda: now[0])
    token = keys.login("viewer")
    assert keys.role(cookie=token) == "viewer"
    assert token not in repr(vars(keys))  # only its hash is kept
    now[0] += 61
    assert keys.role(cookie=token) is None
    tokens = [keys.login("viewer") for _ in range(5)]
    assert [keys.role(cookie=t) for t in tokens] == [None, None, "viewer", "viewer", "viewer"]


# --- 11. 401 for no or a wrong key, 403 for a valid key without the role, everywhere ---------


def test_every_keyed_route_is_401_without_a_valid_key_and_403_for_another_role(make_client):
    view = make_client(viewer_key=VIEWER_KEY, llm_url=None)
    sid = start_session(view)
    admitted = {
        ("POST", "/consent"): {"robot"}, ("POST", "/presence"): {"robot"},
        ("POST", "/sessions"): {"robot"}, ("GET", "/sessions"): {"admin"},
        ("GET", f"/sessions/{sid}"): {"robot", "admin"},
        ("POST", f"/sessions/{sid}/end"): {"robot"},
        ("POST", f"/sessions/{sid}/utterances"): {"robot"},
        ("GET", f"/sessions/{sid}/utterances"): {"robot", "admin"},
        ("POST", f"/sessions/{sid}/events"): {"robot"},
        ("POST", f"/sessions/{sid}/events/batch"): {"robot"},
        ("GET", f"/sessions/{sid}/events"): {"robot", "admin"},
        ("GET", "/admin/stats"): {"admin"}, ("POST", "/admin/kb/reload"): {"admin"},
        ("POST", "/admin/purge"): {"admin"}, ("POST", "/admin/erase"): {"admin"},
        ("GET", "/admin/audit"): {"admin"}, ("GET", "/view/api/config"): {"admin", "viewer"},
        ("GET", "/view/api/sessions"): {"admin", "viewer"},
        ("GET", f"/view/api/sessions/{sid}/replay"): {"admin", "viewer"},
        ("GET", "/view/static/view.js"): {"admin", "viewer"},
        ("PUT", f"/sessions/{sid}/media/camera-0.mp4"): {"robot"},
        ("GET", f"/admin/sessions/{sid}/media"): {"admin"},
        ("GET", f"/admin/sessions/{sid}/media/camera-0.mp4"): {"admin"},
        ("PUT", "/admin/recording"): {"admin"}, ("GET", "/admin/recording"): {"admin"},
        ("GET", "/stations/st-1/recording"): {"robot"},
        ("POST", "/admin/stations/st-1/tablet-token"): {"admin"},
    }  # fmt: skip
    schema_paths = set(view.get("/openapi.json").json()["paths"]) - {
        "/health",
        "/ready",
        "/version",
        "/tablet/{station_id}/dialogue",  # a tablet token, no API key: tests/server/test_tablet.py
    }
    generic = {sid: "{session_id}", "camera-0.mp4": "{name}", "st-1": "{station_id}"}
    listed = {functools.reduce(lambda p, kv: p.replace(*kv), generic.items(), p)
              for _, p in admitted} - {"/view/static/view.js"}  # fmt: skip
    assert schema_paths == listed  # every route with a key is in the table
    keys = {"robot": ROBOT, "admin": ADMIN, "viewer": VIEWER}
    for (method, path), roles in admitted.items():
        for headers in ({}, {"X-API-Key": "wrong-key-0123456789"}):
            assert view.request(method, path, headers=headers).status_code == 401, path
        for role in set(keys) - roles:
            r = view.request(method, path, headers=keys[role])
            assert r.status_code == 403, (method, path, role, r.status_code)


# --- 12. answers cut at a word, with an ellipsis ----------------------------------------------


@pytest.mark.parametrize("stream", [True, False])
def test_a_long_llm_answer_is_cut_at_a_word_and_ends_with_an_ellipsis(make_client, ollama, stream):
    words = [f"Wort{k:03d}verlängert" for k in range(40)]
    ollama.answer = " ".join(words)
    client = make_client(llm=OllamaOptions(url=ollama.url, timeout_s=2.0, max_chars=100,
                                           stream=stream))  # fmt: skip
    sid = start_session(client)
    text = _say(client, sid, "Erzähl mir etwas über Quantenphysik").json()["reply"]["text"]
    assert text.endswith("…") and len(text) <= 100
    kept = text[:-1].split()
    assert kept == words[: len(kept)] and len(kept) >= 4  # whole words only


# --- 8. the data folder ---------------------------------------------------------------------


def test_a_shared_data_folder_keeps_its_mode_and_gets_a_private_one_inside(tmp_path):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    folder = private_folder(shared)
    assert stat.S_IMODE(shared.stat().st_mode) == 0o1777  # was forced to 0700
    assert folder == shared / PRIVATE_SUBFOLDER and stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert private_folder(shared) == folder  # the same one next time


def test_a_private_data_folder_is_used_as_it_is_and_a_new_one_made_private(tmp_path):
    own = tmp_path / "own"
    own.mkdir(mode=0o700)
    os.chmod(own, 0o710)  # the group may enter: open to others
    assert private_folder(own) == own / PRIVATE_SUBFOLDER
    os.chmod(own, 0o700)
    assert private_folder(tmp_path / "own2") == tmp_path / "own2"
    assert stat.S_IMODE((tmp_path / "own2").stat().st_mode) == 0o700
    assert private_folder(own) == own and stat.S_IMODE(own.stat().st_mode) == 0o700


@pytest.mark.parametrize("planted", ["open", "link"])
def test_a_planted_private_folder_is_refused_with_one_line(tmp_path, planted):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    inner = shared / PRIVATE_SUBFOLDER
    if planted == "open":
        inner.mkdir()
        os.chmod(inner, 0o777)
    else:
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        inner.symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ConfigError, match="not a private folder") as err:
        private_folder(shared)
    assert "\n" not in str(err.value)


def test_sayhi_serve_on_a_shared_folder_keeps_its_mode_and_refuses_a_planted_one(
    tmp_path, capsys, monkeypatch
):
    from sayhi.cli import main

    for name in ("SAYHI_ROBOT_KEY", "SAYHI_ADMIN_KEY", "SAYHI_VIEWER_KEY", "SAYHI_DATABASE_URL"):
        monkeypatch.delenv(name, raising=False)
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o1777)
    missing_kb = ["--kb", str(tmp_path / "missing.yaml")]  # stops it after keys and database
    assert main(["serve", "--data-dir", str(shared), "--no-llm", *missing_kb]) == 2
    assert stat.S_IMODE(shared.stat().st_mode) == 0o1777
    inner = shared / PRIVATE_SUBFOLDER
    assert {p.name for p in shared.iterdir()} == {PRIVATE_SUBFOLDER}
    assert {"keys.json", "sayhi.db"} <= {p.name for p in inner.iterdir()}
    os.chmod(inner, 0o755)  # now open to others: refused, with one line
    capsys.readouterr()
    assert main(["serve", "--data-dir", str(shared), "--no-llm", *missing_kb]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "is not a private folder of this user" in errors[0]


# --- 14. stations the server never saw with a consent -----------------------------------------


def test_presence_at_thousands_of_new_stations_keeps_the_snapshot_small(make_client):
    view = make_client(viewer_key=VIEWER_KEY, llm_url=None)
    consented = start_session(view, "real-station")
    view.post(f"/sessions/{consented}/end", json={"reason": "finished"}, headers=ROBOT)
    for k in range(250):
        view.post("/presence", json={"station_id": f"spam-{k}", "present": True}, headers=ROBOT)
    hub = view.app.state.service.hub
    stations = hub.stations()
    assert len(stations) <= 101 and "real-station" in stations and "spam-249" in stations
    _, items = hub.snapshot()
    assert len(json.dumps(items)) < 40_000


def test_an_unconsented_station_expires():
    hub = ViewHub(ViewHubOptions(unknown_station_ttl_s=0.05))
    hub.set_state("ghost", "waiting_consent")
    hub.set_state("kept", "present", known=True)
    threading.Event().wait(0.1)
    hub.set_state("new", "waiting_consent")
    assert set(hub.stations()) == {"kept", "new"}


# --- also seen: after a 500, the keep-alive connection was reset ----------------------------


def test_a_500_leaves_the_keep_alive_connection_usable(live_server, caplog):
    import http.client
    from urllib.parse import urlsplit

    def broken(*args, **kwargs):
        raise RuntimeError(f"cannot count {SECRET}")

    base = live_server(setup=lambda app: setattr(app.state.service, "stats", broken))
    address = urlsplit(base)
    conn = http.client.HTTPConnection(address.hostname, address.port, timeout=10)
    caplog.set_level(logging.DEBUG)
    try:
        conn.request("GET", "/admin/stats", headers=ADMIN)
        first = conn.getresponse()
        assert first.status == 500 and b"logged as" in first.read()
        conn.request("GET", "/health")  # the same connection
        second = conn.getresponse()
        assert second.status == 200, second.read()
    finally:
        conn.close()
    assert "Erika" not in caplog.text and "internal error" in caplog.text
