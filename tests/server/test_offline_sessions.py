"""A session a station opened itself while the back-end was down, sent when it is back."""

from __future__ import annotations

import datetime as dt
import uuid

from server_helpers import ROBOT, count_rows

from sayhi.server._db import Consent, Session


def _open(client, sid, station="st-1", started_at="2026-12-17T10:00:00+00:00"):
    return client.post("/sessions", json={"station_id": station, "session_id": sid,
                                          "started_at": started_at}, headers=ROBOT)  # fmt: skip


def test_a_station_chosen_session_keeps_its_id_and_start_and_asking_again_answers_it(
    client, db_url
):
    sid = str(uuid.uuid4())
    assert _open(client, sid).status_code == 409  # still needs consent, as any session
    assert client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT).status_code == 201
    r = _open(client, sid)
    assert r.status_code == 201, r.text
    assert r.json()["session_id"] == sid
    assert r.json()["started_at"].startswith("2026-12-17T10:00:00")
    again = _open(client, sid)  # a resend after a crash: no second session, no consent used
    assert again.status_code == 200 and again.json()["session_id"] == sid
    assert count_rows(db_url, Session) == 1 and count_rows(db_url, Consent) == 1


def test_a_start_in_the_future_is_taken_as_now_and_another_stations_id_is_409(client):
    client.post("/consent", json={"station_id": "st-1"}, headers=ROBOT)
    assert (
        _open(client, str(uuid.uuid4()), started_at="2999-01-01T00:00:00+00:00").status_code == 422
    )
    sid = str(uuid.uuid4())
    ahead = dt.datetime.now(dt.UTC) + dt.timedelta(minutes=2)  # a station clock ahead
    r = _open(client, sid, started_at=ahead.isoformat())
    assert r.status_code == 201, r.text
    assert dt.datetime.fromisoformat(r.json()["started_at"]) < ahead - dt.timedelta(minutes=1)
    client.post("/consent", json={"station_id": "st-2"}, headers=ROBOT)
    assert _open(client, sid, station="st-2").status_code == 409


def test_utterances_are_in_the_order_they_were_spoken_whatever_order_they_arrive_in(client):
    """A station sends the robot's say when it is over: words heard meanwhile come first."""
    from server_helpers import start_session

    sid = start_session(client)

    def say(speaker, text, at, ref):
        body = {"speaker": speaker, "text": text, "at": at, "client_ref": ref}
        r = client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT)
        assert r.status_code == 201, r.text

    base = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=1)
    at = lambda s: (base + dt.timedelta(seconds=s)).isoformat()  # noqa: E731
    say("user", "Hallo, wo ist das Café?", at(6.0), "u2")  # heard at 6 s, sent first
    say("robot", "Guten Tag!", at(5.0), "u1")  # the robot's greeting, begun at 5 s
    say("robot", "Bis bald!", at(9.0), "u4")
    listed = client.get(f"/sessions/{sid}/utterances", headers=ROBOT).json()
    texts = [u["text"] for u in listed]
    assert texts[:2] == ["Guten Tag!", "Hallo, wo ist das Café?"]
    # the back-end's answer: at the question's time plus what answering took (the station's
    # clock, however far the back-end's own is from it), so before the later "Bis bald!"
    assert listed[2]["speaker"] == "robot" and listed[2]["reply_to"] is not None
    assert texts[3] == "Bis bald!" and len(texts) == 4
    assert [u["seq"] for u in listed] == [1, 2, 3, 4]
    spoken = [u["spoken_at"] for u in listed]
    assert spoken == sorted(spoken)
