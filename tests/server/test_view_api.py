"""The live view's HTTP side on the real back-end (SQLite and PostgreSQL): keys, feed, lists."""

from __future__ import annotations

import datetime as dt
import json

import httpx
import pytest
from fastapi.testclient import TestClient
from server_helpers import ADMIN, ROBOT, start_session
from sqlalchemy import func, select

from sayhi.errors import ConfigError
from sayhi.server import ServerConfig, load_or_create_keys
from sayhi.server._config import load_or_create_viewer_key
from sayhi.server._db import Consent, Event, Session
from sayhi.server._view import ViewServer, create_view_app
from sayhi.server._viewhub import ViewHub

VIEWER_KEY = "viewer-key-0123456789"
VIEWER = {"X-API-Key": VIEWER_KEY}


@pytest.fixture
def view(make_client) -> TestClient:
    return make_client(viewer_key=VIEWER_KEY, llm_url=None)


def hub_of(client: TestClient):
    return client.app.state.service.hub


def post_event(client, sid, type_, **data):
    response = client.post(f"/sessions/{sid}/events", json={"type": type_, "data": data},
                           headers=ROBOT)  # fmt: skip
    assert response.status_code == 201, response.text
    return response


def test_the_view_needs_the_admin_or_viewer_key(view):
    for path in ("/view", "/view/api/config", "/view/stream", "/view/static/view.js",
                 "/view/api/sessions"):  # fmt: skip
        assert view.get(path).status_code == 401, path
        assert view.get(path, headers={"X-API-Key": "wrong-key-0123456789"}).status_code == 401
        assert view.get(path, headers=ROBOT).status_code == 403, path
    page = view.get("/view")
    assert 'action="/view/login"' in page.text and "stations" not in page.text
    assert view.get("/view", headers=VIEWER).status_code == 200
    assert view.get("/view/api/config", headers=ADMIN).json()["role"] == "admin"


def test_the_viewer_key_is_read_only(view):
    sid = start_session(view)
    # a known key of a role the route does not admit: 403, as the robot key on maintenance
    assert view.get("/sessions", headers=VIEWER).status_code == 403
    assert view.get(f"/sessions/{sid}/events", headers=VIEWER).status_code == 403
    assert view.post("/consent", json={"station_id": "x"}, headers=VIEWER).status_code == 403
    assert view.post("/admin/purge", json={}, headers=VIEWER).status_code == 403


def test_login_sets_an_httponly_cookie_that_is_not_the_key(view):
    wrong = view.post("/view/login", data={"key": "nope"}, follow_redirects=False)
    assert wrong.status_code == 401 and "does not open the view" in wrong.text
    robot = view.post("/view/login", data={"key": ROBOT["X-API-Key"]}, follow_redirects=False)
    assert robot.status_code == 403 and "sayhi_view" not in robot.headers.get("set-cookie", "")
    ok = view.post("/view/login", data={"key": VIEWER_KEY}, follow_redirects=False)
    assert ok.status_code == 303 and ok.headers["location"] == "/view"
    cookie = ok.headers["set-cookie"]
    assert "HttpOnly" in cookie and "SameSite=strict" in cookie and "Path=/view" in cookie
    assert VIEWER_KEY not in cookie
    page = view.get("/view")  # the client keeps the cookie
    assert page.status_code == 200 and "/view/static/view.js" in page.text
    assert "script-src 'self'" in page.headers["content-security-policy"]
    view.post("/view/logout")
    assert view.get("/view").status_code == 401


def test_before_consent_only_the_station_state_moves_and_nothing_is_stored(view):
    answer = view.post("/presence", json={"station_id": "st-9", "present": True}, headers=ROBOT)
    assert answer.json()["action"] == "remind_consent"
    hub = hub_of(view)
    assert hub.stations()["st-9"]["state"] == "waiting_consent"
    _, items = hub.snapshot()
    assert [i["type"] for i in items] == ["state"]
    service = view.app.state.service
    with service._reader.begin() as db:
        counts = [db.scalar(select(func.count()).select_from(m)) for m in (Consent, Session, Event)]
    assert counts == [0, 0, 0]
    view.post("/presence", json={"station_id": "st-9", "present": False}, headers=ROBOT)
    assert hub.stations()["st-9"]["state"] == "idle"


def test_stored_events_and_utterances_reach_the_hub_once(view):
    sid = start_session(view, "st-1")
    post_event(view, sid, "timing_decision", frame=0, t=0.0, action="wait",
               scores={"wait": 0.9, "speak": 0.05, "listen": 0.05})  # fmt: skip
    view.post(f"/sessions/{sid}/utterances", headers=ROBOT,
              json={"speaker": "user", "text": "Wann habt ihr geöffnet?", "client_ref": "u1"})  # fmt: skip
    view.post(f"/sessions/{sid}/utterances", headers=ROBOT,
              json={"speaker": "user", "text": "Wann habt ihr geöffnet?", "client_ref": "u1"})  # fmt: skip
    view.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    refused = view.post(f"/sessions/{sid}/events", json={"type": "commit", "data": {}},
                        headers=ROBOT)  # fmt: skip
    assert refused.status_code == 409  # not stored, so not shown
    _, items = hub_of(view).snapshot()
    types = [i["type"] for i in items]
    assert types == ["session_start", "timing_decision", "utterance", "utterance", "session_end",
                     "state"]  # fmt: skip
    answer = [i["data"] for i in items if i["type"] == "utterance"][1]
    assert answer["source"] == "intent" and answer["intent"] == "opening_hours"
    assert hub_of(view).stations()["st-1"]["state"] == "idle"


def test_erasing_a_session_removes_it_from_the_live_view(view):
    sid = start_session(view, "st-1")
    post_event(view, sid, "timing_decision", frame=0, t=0.0, action="wait", scores={})
    other = start_session(view, "st-2")
    post_event(view, other, "timing_decision", frame=0, t=0.0, action="wait", scores={})
    assert view.post("/admin/erase", json={"session_id": sid}, headers=ADMIN).status_code == 200
    _, items = hub_of(view).snapshot()
    assert sid not in {i["session_id"] for i in items}
    assert other in {i["session_id"] for i in items}


def _visit(client, station, opener=None, condition_events=()):
    sid = start_session(client, station)
    post_event(client, sid, "timing_decision", frame=0, t=0.0, action="wait", scores={})
    if opener:
        post_event(client, sid, "greeting", text="Hallo", opener=opener, t=1.0)
    client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    return sid


def test_session_list_filters_and_pages(make_client):
    client = make_client(viewer_key=VIEWER_KEY, llm_url=None, experiment=True, block_size=2)
    robot = [_visit(client, "st-a", "robot") for _ in range(3)]
    user = [_visit(client, "st-b", "user") for _ in range(2)]
    silent = _visit(client, "st-a")

    def ids(**query):
        body = client.get("/view/api/sessions", params=query, headers=VIEWER).json()
        return body["total"], [s["session_id"] for s in body["sessions"]]

    total, page1 = ids(limit=4)
    assert total == 6 and page1 == [silent, *reversed(user), robot[2]]  # newest first
    assert ids(limit=4, offset=4) == (6, [robot[1], robot[0]])
    assert ids(opener="user") == (2, list(reversed(user)))
    assert ids(opener="robot", station_id="st-a") == (3, list(reversed(robot)))
    assert ids(station_id="st-b", opener="robot") == (0, [])
    conditions = {s["session_id"]: s["condition"] for s in
                  client.get("/view/api/sessions", headers=VIEWER).json()["sessions"]}  # fmt: skip
    greet_first = {k for k, v in conditions.items() if v == "greet_first"}
    assert len(greet_first) == 3  # block randomisation: half of 6
    assert set(ids(condition="greet_first")[1]) == greet_first
    today = dt.datetime.now(dt.UTC).date()
    assert ids(date=today.isoformat())[0] == 6
    assert ids(date=(today - dt.timedelta(days=1)).isoformat())[0] == 0
    listed = client.get("/view/api/sessions", headers=VIEWER).json()["sessions"]
    assert {s["opener"] for s in listed} == {"robot", "user", None}
    assert client.get("/view/api/sessions", params={"condition": "x"},
                      headers=VIEWER).status_code == 422  # fmt: skip


def test_replay_returns_the_stored_timeline(view):
    sid = _visit(view, "st-1", "robot")
    body = view.get(f"/view/api/sessions/{sid}/replay", headers=VIEWER).json()
    assert body["session"]["session_id"] == sid
    assert body["timeline"]["greeting"]["t"] == 1.0
    assert body["timeline"]["decisions"]["t"] == [0.0]
    missing = view.get("/view/api/sessions/00000000-0000-4000-8000-000000000000/replay",
                       headers=VIEWER)  # fmt: skip
    assert missing.status_code == 404


def test_a_viewer_key_equal_to_another_key_is_refused():
    with pytest.raises(ConfigError, match="must all differ"):
        ServerConfig(database_url="sqlite://", robot_key="r" * 16, admin_key="a" * 16,
                     viewer_key="r" * 16)  # fmt: skip
    with pytest.raises(ConfigError, match="viewer_key must be at least 16"):
        ServerConfig(database_url="sqlite://", robot_key="r" * 16, admin_key="a" * 16,
                     viewer_key="short")  # fmt: skip


def test_the_viewer_key_is_added_to_an_existing_key_file(tmp_path):
    path = tmp_path / "keys.json"
    robot, admin = load_or_create_keys(path)
    viewer = load_or_create_viewer_key(path)
    assert len(viewer) >= 16 and viewer not in (robot, admin)
    assert load_or_create_viewer_key(path) == viewer
    assert load_or_create_keys(path) == (robot, admin)
    assert path.stat().st_mode & 0o077 == 0
    assert json.loads(path.read_text())["viewer_key"] == viewer


def test_the_robots_own_view_server_streams_what_the_loop_publishes():
    hub = ViewHub()
    with ViewServer(create_view_app(hub, VIEWER_KEY)) as server:
        with httpx.Client(base_url=server.base, headers=VIEWER) as http:
            assert http.get("/view/api/config").json()["sessions"] is False
            assert http.get("/view/api/sessions").status_code == 404
            assert http.get("/view/stream", headers={"X-API-Key": "x" * 20}).status_code == 401
            hub.set_state("robot-1", "waiting_consent")
            with http.stream("GET", "/view/stream") as stream:
                lines = stream.iter_lines()
                assert next(lines) == "event: snapshot"
                snapshot = json.loads(next(lines).removeprefix("data: "))
                assert [i["data"]["state"] for i in snapshot] == ["waiting_consent"]
                hub.publish({"type": "commit", "station_id": "robot-1", "session_id": "local-1",
                             "data": {"action": "greet", "frame": 12, "t": 1.2}})  # fmt: skip
                kinds = []
                for line in lines:
                    if line.startswith("data: "):
                        kinds += [i["type"] for i in json.loads(line[6:])]
                    if "commit" in kinds:
                        break
                assert kinds == ["state", "commit"]  # in_session, then the commit


@pytest.fixture(scope="module")
def demo():
    from sayhi.server._viewdemo import demo_policy

    return demo_policy(seed=0)


def test_the_demo_visit_posts_the_documented_events(view, demo):
    from sayhi.server._viewdemo import DemoVisit, replay_visit

    policy, interactions = demo
    visitor = interactions[1]
    view.headers.update(ROBOT)
    sid = replay_visit(view, visitor, policy, DemoVisit(speed=100), sleep=lambda s: None)
    events = view.get(f"/sessions/{sid}/events").json()
    by_type = {}
    for e in events:
        by_type.setdefault(e["type"], []).append(e["data"])
    decisions = by_type["timing_decision"]
    assert [d["frame"] for d in decisions] == list(range(len(visitor)))
    assert all(set(d["scores"]) == {"wait", "speak", "listen"} for d in decisions)
    assert all(len(d["pose2d"]) == 33 for d in decisions)
    assert len(by_type.get("commit", [])) <= 1 and len(by_type["greeting"]) == 1
    assert by_type["greeting"][0]["opener"] in ("robot", "user")
    assert all({"policy", "post"} <= set(d["stages"]) for d in by_type["latency"])
    assert by_type["session_end"] == [{"reason": "user_left", "t": by_type["session_end"][0]["t"]}]
    sources = [u["source"] for u in view.get(f"/sessions/{sid}/utterances").json()]
    assert "intent" in sources and "fallback" in sources
    assert view.get(f"/sessions/{sid}").json()["end_reason"] == "user_left"
