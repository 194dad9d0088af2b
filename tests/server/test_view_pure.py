"""The live view's pure parts: the hub, the replay timeline, the keys, the vendored chart."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
from importlib import resources

import pytest
from fastapi import HTTPException

from sayhi.server._view import ViewKeys
from sayhi.server._viewhub import (
    ViewEventError,
    ViewHub,
    ViewHubOptions,
    replay_timeline,
    state_after_presence,
)

T0 = dt.datetime(2026, 5, 1, 14, 0, tzinfo=dt.UTC)


def decision(t: float, station="a", session="s1", **scores) -> dict:
    scores = scores or {"wait": 0.7, "speak": 0.2, "listen": 0.1}
    return {"type": "timing_decision", "station_id": station, "session_id": session,
            "data": {"frame": round(t * 10), "t": t, "action": "wait", "scores": scores}}  # fmt: skip


def test_before_consent_the_hub_keeps_only_the_station_state():
    hub = ViewHub()
    hub.set_state("a", state_after_presence("remind_consent"))
    for type_ in ("presence", "timing_decision", "utterance", "greeting"):
        with pytest.raises(ViewEventError, match="session_id of a consented session"):
            hub.publish({"type": type_, "station_id": "a", "data": {"present": True}})
    seq, items = hub.snapshot()
    assert [(i["type"], i["data"]) for i in items] == [("state", {"state": "waiting_consent"})]
    assert hub.sessions() == []


def test_presence_answers_map_to_station_states():
    assert state_after_presence("remind_consent") == "waiting_consent"
    assert state_after_presence("idle") == "idle"
    for action in ("decide", "greet", "listen"):
        assert state_after_presence(action) == "present"


def test_two_stations_keep_their_own_sessions():
    hub = ViewHub()
    hub.publish(decision(0.0, "a", "s1"))
    hub.publish(decision(0.0, "b", "s2", wait=0.1, speak=0.8, listen=0.1))
    hub.publish({"type": "utterance", "station_id": "b", "session_id": "s2",
                 "data": {"seq": 1, "speaker": "user", "text": "Hallo"}})  # fmt: skip
    _, items = hub.snapshot()
    by_station = {s: [i for i in items if i["station_id"] == s] for s in ("a", "b")}
    assert {i["session_id"] for i in by_station["a"]} == {"s1"}
    assert [i["type"] for i in by_station["b"]] == ["state", "timing_decision", "utterance"]
    assert by_station["b"][1]["data"]["scores"]["speak"] == 0.8
    with pytest.raises(ViewEventError, match="another station"):
        hub.publish(decision(0.1, "a", "s2"))


def test_the_chart_keeps_the_last_30_seconds_of_session_time():
    hub = ViewHub(ViewHubOptions(window_s=30.0))
    for frame in range(451):  # 45 s at 10 fps
        hub.publish(decision(frame / 10))
    _, items = hub.snapshot()
    ts = [i["data"]["t"] for i in items if i["type"] == "timing_decision"]
    assert ts[0] == pytest.approx(15.0) and ts[-1] == pytest.approx(45.0)
    assert len(ts) == 301


def test_a_new_session_replaces_the_previous_one_at_its_station():
    hub = ViewHub()
    hub.publish(decision(0.0, session="s1"))
    hub.publish({"type": "session_end", "station_id": "a", "session_id": "s1",
                 "data": {"reason": "user_left"}})  # fmt: skip
    assert hub.stations()["a"]["state"] == "idle"
    hub.publish(decision(0.0, session="s2"))
    _, items = hub.snapshot()
    assert {i["session_id"] for i in items if i["type"] != "state"} == {"s2"}
    assert hub.stations()["a"] == {**hub.stations()["a"], "state": "in_session", "session_id": "s2"}
    # A late item of the ended session (an answer that took seconds) does not take over.
    with pytest.raises(ViewEventError, match="has ended"):
        hub.publish(decision(9.0, session="s1"))
    assert hub.stations()["a"]["session_id"] == "s2"


def test_since_gives_new_items_and_asks_to_resync_after_the_backlog():
    hub = ViewHub(ViewHubOptions(backlog=10))
    hub.publish(decision(0.0))
    seq, _ = hub.snapshot()
    hub.publish(decision(0.1))
    new = hub.since(seq)
    assert [i["data"]["t"] for i in new] == [0.1]
    assert hub.since(new[-1]["seq"]) == []
    for k in range(20):
        hub.publish(decision(0.2 + k / 10))
    assert hub.since(seq) is None  # items after seq were dropped: take a snapshot


def test_forget_drops_a_session_everywhere():
    hub = ViewHub()
    hub.publish(decision(0.0, "a", "s1"))
    hub.publish(decision(0.0, "b", "s2"))
    seq0 = 0
    assert hub.forget(["s1", "unknown"]) == ["s1"]
    _, items = hub.snapshot()
    assert {i["session_id"] for i in items if i["type"] != "state"} == {"s2"}
    backlog = hub.since(seq0)
    assert all(i["session_id"] != "s1" or i["type"] == "forget" for i in backlog)
    assert [i["type"] for i in backlog if i["session_id"] == "s1"] == ["forget"]


@pytest.mark.parametrize(
    "event",
    [
        "not a dict",
        {"station_id": "a", "session_id": "s", "data": {}},
        {"type": "commit", "session_id": "s", "data": {}},
        {"type": "commit", "station_id": "a", "session_id": "s", "data": []},
        {"type": "commit", "station_id": "a", "session_id": 5, "data": {}},
        {"type": "state", "station_id": "a", "data": {"state": "dancing"}},
    ],
)
def test_malformed_events_are_refused_with_a_clear_error(event):
    with pytest.raises(ViewEventError):
        ViewHub().publish(event)


def _event(seq, type_, t, data=None, lag_s=0.0):
    data = {**(data or {}), "t": t}
    at = T0 + dt.timedelta(seconds=t + lag_s)
    return {"seq": seq, "type": type_, "at": at.isoformat(), "data": data}


def test_replay_timeline_puts_everything_on_the_loop_clock():
    # The robot's session began 2.0 s before the back-end's row was written.
    session = {"started_at": (T0 + dt.timedelta(seconds=2.0)).isoformat()}
    events = [
        _event(1, "presence", 0.0, {"present": True}),
        _event(2, "timing_decision", 0.0, {"action": "wait", "scores": {"wait": 0.9, "speak": 0.05,
                                                                          "listen": 0.05}}),
        _event(3, "timing_decision", 0.1, {"action": "speak", "scores": {"wait": 0.1, "speak": 0.8,
                                                                           "listen": 0.1}}),
        _event(4, "commit", 0.1, {"action": "greet", "frame": 1}),
        _event(5, "greeting", 0.1, {"text": "Hallo!", "opener": "robot"}, lag_s=0.03),
        _event(6, "session_end", 5.0, {"reason": "user_left"}),
    ]  # fmt: skip
    utterances = [
        {"id": 10, "seq": 1, "speaker": "robot", "text": "Hallo!", "source": "robot",
         "spoken_at": (T0 + dt.timedelta(seconds=0.1)).isoformat()},
        {"id": 11, "seq": 2, "speaker": "user", "text": "Wann?",
         "spoken_at": (T0 + dt.timedelta(seconds=3.0)).isoformat()},
        # answered by the server, whose clock is 1 s behind the robot's
        {"id": 12, "seq": 3, "speaker": "robot", "text": "10 Uhr", "source": "intent",
         "reply_to": 11, "spoken_at": (T0 + dt.timedelta(seconds=2.2)).isoformat()},
    ]  # fmt: skip
    tl = replay_timeline(session, events, utterances)
    assert tl["decisions"]["t"] == [0.0, 0.1]
    assert tl["decisions"]["speak"] == [0.05, 0.8]
    assert tl["commits"] == [{"t": 0.1, "action": "greet", "frame": 1}]
    assert tl["greeting"]["t"] == 0.1 and tl["greeting"]["text"] == "Hallo!"
    assert [u["t"] for u in tl["utterances"]] == [0.1, 3.0, 3.0]  # answer not before question
    assert tl["end"] == {"t": 5.0, "reason": "user_left"}
    assert tl["duration"] == 5.0


def test_replay_without_loop_times_uses_the_session_start():
    session = {"started_at": T0.isoformat()}
    events = [{"seq": 1, "type": "timing_decision", "at": (T0 + dt.timedelta(seconds=1.5)).isoformat(),
               "data": {"label": "listen"}}]  # fmt: skip
    tl = replay_timeline(session, events, [])
    assert tl["decisions"]["t"] == [1.5]
    assert tl["decisions"]["wait"] == [None]
    assert tl["greeting"] is None


def test_view_keys_accept_admin_and_viewer_and_refuse_the_robot():
    keys = ViewKeys({"admin": "a" * 20, "viewer": "v" * 20}, {"robot": "r" * 20})
    assert keys.role("a" * 20) == "admin"
    assert keys.role("v" * 20) == "viewer"
    assert keys.role(cookie=keys.login("viewer")) == "viewer"
    assert keys.role("x" * 20) is None and keys.role() is None
    assert keys.role(cookie="v" * 20) is None  # the cookie is a login token, not the key
    with pytest.raises(HTTPException) as err:
        keys.role("r" * 20)
    assert err.value.status_code == 403


def test_vendored_uplot_matches_its_record():
    folder = resources.files("sayhi.server").joinpath("view")
    record = json.loads(folder.joinpath("VENDOR.json").read_text())["uPlot"]
    assert record["version"] == "1.6.32" and record["licence"].startswith("MIT")
    for name, digest in record["files_sha256"].items():
        assert hashlib.sha256(folder.joinpath(name).read_bytes()).hexdigest() == digest, name
    assert "(v1.6.32)" in folder.joinpath("uPlot.iife.min.js").read_text()[:100]


def test_the_loop_s_departing_state_is_shown_as_idle_and_an_unknown_one_refused():
    from sayhi.server import ViewEventError, ViewHub

    hub = ViewHub()
    hub.publish({"type": "state", "station_id": "s", "data": {"state": "waiting_consent"}})
    hub.publish({"type": "state", "station_id": "s", "data": {"state": "departing"}})
    assert hub.stations()["s"]["state"] == "idle"
    with pytest.raises(ViewEventError):
        hub.publish({"type": "state", "station_id": "s", "data": {"state": "dancing"}})
