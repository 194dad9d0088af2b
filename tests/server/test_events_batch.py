"""``POST /sessions/{id}/events/batch``: a station catching up sends its events in order, at once."""

from __future__ import annotations

from server_helpers import ROBOT, count_rows, start_session

from sayhi.server._db import Event


def _events(n, start=0, **extra):
    return [{"type": "timing_decision", "at": f"2026-12-17T10:00:{k % 60:02d}+00:00",
             "data": {"frame": k}, "client_ref": f"e{k}", **extra}
            for k in range(start, start + n)]  # fmt: skip


def test_a_batch_is_stored_in_order_and_a_resend_is_not_doubled(client, db_url):
    sid = start_session(client)
    r = client.post(f"/sessions/{sid}/events/batch", json={"events": _events(5)}, headers=ROBOT)
    assert r.status_code == 201, r.text
    assert [e["seq"] for e in r.json()] == [1, 2, 3, 4, 5]
    again = client.post(f"/sessions/{sid}/events/batch", json={"events": _events(7)},
                        headers=ROBOT)  # fmt: skip
    assert again.status_code == 201, again.text
    assert [e["seq"] for e in again.json()] == [1, 2, 3, 4, 5, 6, 7]  # 5 from the store, 2 new
    listed = client.get(f"/sessions/{sid}/events", headers=ROBOT).json()
    assert [e["data"]["frame"] for e in listed] == list(range(7))
    assert count_rows(db_url, Event, session_id=sid) == 7


def test_a_batch_with_one_bad_event_stores_none_of_them(client, db_url):
    sid = start_session(client)
    client.post(f"/sessions/{sid}/events/batch", json={"events": _events(1)}, headers=ROBOT)
    clash = _events(3)
    clash[0]["data"] = {"frame": 99}  # e0 again, with other data: a client_ref reused
    r = client.post(f"/sessions/{sid}/events/batch", json={"events": clash}, headers=ROBOT)
    assert r.status_code == 409, r.text
    assert count_rows(db_url, Event, session_id=sid) == 1


def test_a_batch_to_an_ended_session_is_409_unless_it_was_all_stored(client):
    sid = start_session(client)
    client.post(f"/sessions/{sid}/events/batch", json={"events": _events(2)}, headers=ROBOT)
    assert client.post(f"/sessions/{sid}/end", json={"reason": "finished"},
                       headers=ROBOT).status_code == 200  # fmt: skip
    resend = client.post(f"/sessions/{sid}/events/batch", json={"events": _events(2)},
                         headers=ROBOT)  # fmt: skip
    assert resend.status_code == 201
    late = client.post(f"/sessions/{sid}/events/batch", json={"events": _events(3)},
                       headers=ROBOT)  # fmt: skip
    assert late.status_code == 409


def test_an_empty_or_oversized_batch_is_422(client):
    sid = start_session(client)
    for events in ([], _events(501)):
        r = client.post(f"/sessions/{sid}/events/batch", json={"events": events}, headers=ROBOT)
        assert r.status_code in (413, 422), r.text
