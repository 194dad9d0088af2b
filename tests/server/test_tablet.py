"""The visitor's tablet: its token per station, and the dialogue it may see (SQLite and PostgreSQL)."""

from __future__ import annotations

import hashlib
import logging

from server_helpers import ADMIN, ROBOT, start_session
from sqlalchemy import create_engine, select

from sayhi.server._db import TabletToken

SECRET = "Mein Name ist Erika Mustermann-4711"


def _token(client, station="st-1") -> str:
    r = client.post(f"/admin/stations/{station}/tablet-token", headers=ADMIN)
    assert r.status_code == 200, r.text
    return r.json()["token"]


def _dialogue(client, token, station="st-1", how="header"):
    if how == "header":
        return client.get(f"/tablet/{station}/dialogue", headers={"X-Tablet-Token": token})
    return client.get(f"/tablet/{station}/dialogue", params={"token": token})


def _say(client, sid, text, speaker="user", language="de"):
    body = {"speaker": speaker, "text": text, "language": language}
    r = client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)
    assert r.status_code == 201, r.text


def test_a_token_is_random_stored_hashed_audited_and_admin_only(client, db_url):
    assert client.post("/admin/stations/st-1/tablet-token", headers=ROBOT).status_code == 403
    assert client.post("/admin/stations/st-1/tablet-token").status_code == 401
    assert client.post("/admin/stations/a%00b/tablet-token", headers=ADMIN).status_code == 422
    first, second = _token(client), _token(client, "st-2")
    assert len(first) >= 40 and first != second
    engine = create_engine(db_url)
    with engine.connect() as conn:
        stored = dict(conn.execute(select(TabletToken.station_id, TabletToken.token_sha256)).all())
    engine.dispose()
    assert stored == {"st-1": hashlib.sha256(first.encode()).hexdigest(),
                      "st-2": hashlib.sha256(second.encode()).hexdigest()}  # fmt: skip
    audit = client.get("/admin/audit", headers=ADMIN).json()
    assert [(a["action"], a["detail"]) for a in audit] == [
        ("tablet_token", {"station_id": "st-2"}), ("tablet_token", {"station_id": "st-1"}),
    ]  # fmt: skip
    assert first not in str(audit) and second not in str(audit)


def test_only_the_current_token_of_this_station_opens_its_dialogue(client):
    old = _token(client)
    assert _dialogue(client, old).status_code == 200  # the positive control
    assert _dialogue(client, old, how="query").status_code == 200
    new = _token(client)  # rotation: the old one stops working
    assert _dialogue(client, old).status_code == 401
    assert _dialogue(client, old, how="query").status_code == 401
    assert _dialogue(client, new).status_code == 200
    other = _token(client, "st-2")
    assert _dialogue(client, other, "st-1").status_code == 403  # another station's token
    assert _dialogue(client, other, "st-2").status_code == 200
    assert client.get("/tablet/st-1/dialogue").status_code == 401  # no token
    assert _dialogue(client, "x" * 43).status_code == 401
    assert _dialogue(client, "x" * 500).status_code == 422  # bounded
    for key in (ROBOT, ADMIN):  # the API keys are no tablet tokens
        assert client.get("/tablet/st-1/dialogue", headers=key).status_code == 401
    for path in ("/sessions", "/admin/audit", "/view/api/sessions"):  # nor is a token a key
        assert client.get(path, headers={"X-API-Key": new}).status_code == 401


def test_the_dialogue_is_the_current_sessions_only_and_empty_around_it(client):
    token = _token(client)
    nothing = {"active": False, "language": None, "utterances": []}
    assert _dialogue(client, token).json() == nothing  # before consent
    client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT)
    assert _dialogue(client, token).json() == nothing  # consent, no session yet
    sid = client.post("/sessions", json={"station_id": "st-1"}, headers=ROBOT).json()["session_id"]
    assert _dialogue(client, token).json() == {"active": True, "language": None, "utterances": []}
    _say(client, sid, "Hallo!", speaker="robot")
    _say(client, sid, "Wann habt ihr geöffnet?")
    other = start_session(client, "st-2")
    _say(client, other, "Where is the toilet?", language="en")  # another station: never shown
    shown = _dialogue(client, token).json()
    assert shown["active"] is True and shown["language"] == "de"
    turns = shown["utterances"]
    assert [(t["seq"], t["speaker"]) for t in turns] == [(1, "robot"), (2, "user"), (3, "robot")]
    assert turns[1]["text"] == "Wann habt ihr geöffnet?" and turns[2]["text"]  # answered
    assert "toilet" not in str(shown)
    assert set(turns[0]) == {"seq", "speaker", "text", "language"}  # nothing else of the row
    client.post(f"/sessions/{sid}/end", json={"reason": "user_left"}, headers=ROBOT)
    assert _dialogue(client, token).json() == nothing  # after the session ended
    nxt = start_session(client)
    _say(client, nxt, "Do you have a café?", language="en")
    shown = _dialogue(client, token).json()
    assert shown["language"] == "en" and shown["utterances"][0]["text"] == "Do you have a café?"
    assert "geöffnet" not in str(shown)  # the earlier visitor's words are gone


def test_the_tablet_shows_only_the_last_turns_of_a_long_session(client):
    token = _token(client)
    sid = start_session(client)
    for k in range(45):
        _say(client, sid, f"robot line {k}", speaker="robot")
    turns = _dialogue(client, token).json()["utterances"]
    assert len(turns) == 40 and turns[0]["seq"] == 6 and turns[-1]["text"] == "robot line 44"


def test_a_session_its_station_left_open_leaves_the_tablet_once_it_sends_nothing(
    client, db_url
):
    import datetime as dt

    from sqlalchemy.orm import Session as OrmSession

    from sayhi.server._db import Event, Session, Utterance
    from sayhi.server._station import TABLET_IDLE_S

    token = _token(client)
    sid = start_session(client)
    _say(client, sid, "Hallo!")
    event = {"type": "latency", "data": {"t": 1.0}}
    assert client.post(f"/sessions/{sid}/events", json=event, headers=ROBOT).status_code == 201
    assert _dialogue(client, token).json()["active"] is True  # alive: shown (the control)

    def age(seconds: float) -> None:  # everything of the session is this much older
        back = dt.timedelta(seconds=seconds)
        engine = create_engine(db_url)
        with OrmSession(engine) as db, db.begin():
            for row in db.scalars(select(Session).where(Session.id == sid)):
                row.started_at -= back
            for row in db.scalars(select(Event).where(Event.session_id == sid)):
                row.at -= back
            for row in db.scalars(select(Utterance).where(Utterance.session_id == sid)):
                row.received_at -= back
        engine.dispose()

    age(TABLET_IDLE_S / 2)
    assert _dialogue(client, token).json()["active"] is True  # quiet for a while: still shown
    age(TABLET_IDLE_S)
    assert _dialogue(client, token).json() == {"active": False, "language": None,
                                               "utterances": []}  # fmt: skip
    assert client.post(f"/sessions/{sid}/events", json=event, headers=ROBOT).status_code == 201
    assert _dialogue(client, token).json()["active"] is True  # the station is back: shown again
    nxt = start_session(client)  # a new session of the station is shown at once
    _say(client, nxt, "Do you have a café?", language="en")
    assert _dialogue(client, token).json()["utterances"][0]["text"] == "Do you have a café?"


def test_nothing_is_shown_after_an_erasure(client):
    token = _token(client)
    sid = start_session(client)
    _say(client, sid, SECRET)
    assert SECRET in str(_dialogue(client, token).json())
    client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN)
    assert _dialogue(client, token).json()["utterances"] == []


def test_the_page_and_its_files_hold_no_data_and_send_the_security_headers(client):
    page = client.get("/tablet/st-1")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "script-src 'self'" in page.headers["content-security-policy"]
    assert page.headers["referrer-policy"] == "no-referrer"
    assert '<script src="/tablet/_/tablet.js">' in page.text
    js = client.get("/tablet/_/tablet.js")
    assert js.status_code == 200 and "textContent" in js.text and "innerHTML" not in js.text
    assert client.get("/tablet/_/tablet.css").status_code == 200
    assert client.get("/tablet/_/view.js").status_code == 404  # only the tablet's files
    assert client.get("/tablet/_/..%2f_view.py").status_code == 404
    assert client.get("/tablet/bad%00station").status_code == 422


def test_the_log_holds_nothing_the_tablet_shows(client, caplog):
    caplog.set_level(logging.DEBUG)
    token = _token(client)
    sid = start_session(client)
    _say(client, sid, SECRET)
    assert SECRET in str(_dialogue(client, token).json())
    assert _dialogue(client, token, "st-2").status_code == 403
    logging.getLogger("sayhi.server").info("marker")  # the log is captured (positive control)
    assert "marker" in caplog.text
    assert "Erika" not in caplog.text and "4711" not in caplog.text and token not in caplog.text
