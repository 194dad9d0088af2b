"""The station's recording: settings per station, recordings of sessions, erasure of their files.

On SQLite and PostgreSQL (``db_url``); the files go to the test's own media
folder (``tmp_path / "media"``, set by ``make_client``).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import logging
import socket
import tracemalloc
from urllib.parse import urlsplit

import httpx
import pytest
from server_helpers import ADMIN, ROBOT, count_rows, start_session
from sqlalchemy import create_engine, delete, update

from sayhi.server._db import Consent, MediaFile, Session

VIDEO = {**ROBOT, "Content-Type": "video/mp4"}
AUDIO = {**ROBOT, "Content-Type": "audio/mp4"}
CLIP = b"\x00\x00\x00\x18ftypmp42" + bytes(range(256)) * 40  # 10 KiB that start like an MP4


def _record(client, station="st-1", video=True, audio=True):
    body = {"station_id": station, "video": video, "audio": audio}
    r = client.put("/admin/recording", json=body, headers=ADMIN)
    assert r.status_code == 200, r.text
    return r.json()


def _put(client, sid, name, data=CLIP, headers=VIDEO):
    return client.put(f"/sessions/{sid}/media/{name}", content=data, headers=headers)


def _files(tmp_path) -> list[str]:
    media = tmp_path / "media"
    return sorted(str(p.relative_to(media)) for p in media.rglob("*") if p.is_file())


# --- recording settings -------------------------------------------------------------


def test_a_station_never_set_records_nothing_and_an_admin_sets_it(client):
    r = client.get("/stations/bonn-1/recording", headers=ROBOT)
    assert r.status_code == 200 and r.json() == {"video": False, "audio": False}
    assert client.get("/admin/recording", headers=ADMIN).json() == []
    before = dt.datetime.now(dt.UTC)
    set_ = _record(client, "bonn-1", video=True, audio=False)
    assert (set_["station_id"], set_["video"], set_["audio"]) == ("bonn-1", True, False)
    assert dt.datetime.fromisoformat(set_["changed_at"]) >= before - dt.timedelta(seconds=1)
    assert client.get("/stations/bonn-1/recording", headers=ROBOT).json() == {
        "video": True, "audio": False,
    }  # fmt: skip
    _record(client, "bonn-2", video=False, audio=True)
    listed = client.get("/admin/recording", headers=ADMIN).json()
    assert [(s["station_id"], s["video"], s["audio"]) for s in listed] == [
        ("bonn-1", True, False), ("bonn-2", False, True),
    ]  # fmt: skip
    audit = client.get("/admin/audit", headers=ADMIN).json()
    assert [a["action"] for a in audit] == ["recording_set", "recording_set"]
    assert audit[1]["detail"] == {"station_id": "bonn-1", "video": True, "audio": False}
    assert audit[1]["actor"] == "admin"


def test_recording_settings_need_the_right_key_and_strict_fields(client):
    body = {"station_id": "st-1", "video": True, "audio": True}
    assert client.put("/admin/recording", json=body, headers=ROBOT).status_code == 403
    assert client.put("/admin/recording", json=body).status_code == 401
    assert client.get("/stations/st-1/recording", headers=ADMIN).status_code == 403
    for bad in ({**body, "video": "yes"}, {**body, "audio": 1}, {"station_id": "st-1"},
                {**body, "station_id": "../etc"}, {**body, "extra": 1}):  # fmt: skip
        r = client.put("/admin/recording", json=bad, headers=ADMIN)
        assert r.status_code == 422, bad
    assert client.get("/stations/a%00b/recording", headers=ROBOT).status_code == 422
    assert client.get("/admin/recording", headers=ADMIN).json() == []  # nothing was set


# --- recordings of a session --------------------------------------------------------


def test_a_recording_is_stored_listed_downloaded_and_replaced(client, tmp_path):
    _record(client)
    sid = start_session(client)
    r = _put(client, sid, "camera-0.mp4")
    assert r.status_code == 201, r.text
    digest = hashlib.sha256(CLIP).hexdigest()
    assert r.json() == {"name": "camera-0.mp4", "bytes": len(CLIP), "sha256": digest,
                        "content_type": "video/mp4"}  # fmt: skip
    assert _put(client, sid, "audio.m4a", b"m4a" * 100, AUDIO).status_code == 201
    assert _files(tmp_path) == [f"{sid}/audio.m4a", f"{sid}/camera-0.mp4"]
    listed = client.get(f"/admin/sessions/{sid}/media", headers=ADMIN).json()
    assert [m["name"] for m in listed] == ["audio.m4a", "camera-0.mp4"]
    got = client.get(f"/admin/sessions/{sid}/media/camera-0.mp4", headers=ADMIN)
    assert got.status_code == 200 and got.content == CLIP
    assert got.headers["content-type"] == "video/mp4" and got.headers["x-content-sha256"] == digest
    # the same name again replaces file and row (one row, the new bytes)
    again = _put(client, sid, "camera-0.mp4", b"second take" * 10)
    assert again.status_code == 201 and again.json()["bytes"] == 110
    got = client.get(f"/admin/sessions/{sid}/media/camera-0.mp4", headers=ADMIN)
    assert got.content == b"second take" * 10
    assert len(client.get(f"/admin/sessions/{sid}/media", headers=ADMIN).json()) == 2
    assert not list((tmp_path / "media" / "incoming").iterdir())  # no temporary file left


def test_recordings_need_the_robot_key_to_send_and_the_admin_key_to_read(client):
    _record(client)
    sid = start_session(client)
    assert _put(client, sid, "camera-0.mp4", headers={**ADMIN, "Content-Type": "video/mp4"}
                ).status_code == 403  # fmt: skip
    assert _put(client, sid, "camera-0.mp4").status_code == 201
    assert client.get(f"/admin/sessions/{sid}/media", headers=ROBOT).status_code == 403
    assert client.get(f"/admin/sessions/{sid}/media/camera-0.mp4", headers=ROBOT).status_code == 403
    missing = "00000000-0000-4000-8000-000000000000"
    assert client.get(f"/admin/sessions/{missing}/media", headers=ADMIN).status_code == 404
    assert client.get(f"/admin/sessions/{sid}/media/other.mp4", headers=ADMIN).status_code == 404
    assert _put(client, missing, "camera-0.mp4").status_code == 404


def test_a_recording_whose_file_was_removed_by_hand_is_a_clear_410(client, tmp_path):
    _record(client)
    sid = start_session(client)
    assert _put(client, sid, "camera-0.mp4").status_code == 201
    assert _put(client, sid, "audio.m4a", b"m4a" * 100, AUDIO).status_code == 201
    (tmp_path / "media" / sid / "camera-0.mp4").unlink()  # outside the server
    got = client.get(f"/admin/sessions/{sid}/media/camera-0.mp4", headers=ADMIN)
    assert got.status_code == 410, got.text
    assert "camera-0.mp4" in got.json()["detail"] and "missing" in got.json()["detail"]
    other = client.get(f"/admin/sessions/{sid}/media/audio.m4a", headers=ADMIN)  # the control
    assert other.status_code == 200 and other.content == b"m4a" * 100


def test_the_setting_at_the_sessions_start_decides_per_kind(client, tmp_path):
    _record(client, video=False, audio=True)
    sid = start_session(client)
    _record(client, video=True, audio=False)  # changed during the session: not for this one
    refused = _put(client, sid, "camera-0.mp4")
    assert refused.status_code == 409 and "video recording was off" in refused.json()["detail"]
    assert (
        _put(
            client, sid, "audio.wav", b"RIFF" * 64, {**ROBOT, "Content-Type": "audio/wav"}
        ).status_code
        == 201
    )  # fmt: skip  (the positive control: audio was on)
    assert _files(tmp_path) == [f"{sid}/audio.wav"]
    client.post(f"/sessions/{sid}/end", json={"reason": "finished"}, headers=ROBOT)
    later = start_session(client)  # the new setting holds from the next session on
    assert _put(client, later, "camera-0.mp4").status_code == 201
    assert _put(client, later, "audio.m4a", b"x" * 10, AUDIO).status_code == 409


def test_nothing_is_recorded_for_a_session_without_consent(client, db_url, tmp_path):
    _record(client)
    sid = start_session(client)
    engine = create_engine(db_url)
    with engine.begin() as conn:  # the consent gone (e.g. withdrawn), the session still there
        conn.execute(delete(Consent).where(Consent.session_id == sid))
    engine.dispose()
    r = _put(client, sid, "camera-0.mp4")
    assert r.status_code == 409 and "no consent" in r.json()["detail"]
    assert _files(tmp_path) == [] and count_rows(db_url, MediaFile) == 0


def test_a_recording_over_the_limit_is_413_and_leaves_nothing(make_client, db_url, tmp_path):
    client = make_client(media_max_bytes=4096)
    _record(client)
    sid = start_session(client)
    declared = _put(client, sid, "camera-0.mp4", b"x" * 4097)
    assert declared.status_code == 413 and "4096 bytes" in declared.json()["detail"]

    def chunks():  # no Content-Length: counted while it streams
        for _ in range(10):
            yield b"y" * 1000

    streamed = _put(client, sid, "camera-1.mp4", chunks())
    assert streamed.status_code == 413
    assert _files(tmp_path) == [] and count_rows(db_url, MediaFile) == 0
    assert _put(client, sid, "camera-0.mp4", b"x" * 4096).status_code == 201  # at the limit


def test_a_recording_larger_than_the_json_body_limit_streams_through(client, tmp_path):
    _record(client)
    sid = start_session(client)
    big = bytes(range(256)) * 4096 * 3  # 3 MiB: 48 times --max-body-kib 64
    r = _put(client, sid, "camera-0.mp4", big)
    assert r.status_code == 201 and r.json()["sha256"] == hashlib.sha256(big).hexdigest()
    assert (tmp_path / "media" / sid / "camera-0.mp4").read_bytes() == big


# --- hostile names, types and bodies ------------------------------------------------


@pytest.mark.parametrize(
    "name",
    ["..", "..mp4", "a..mp4", "%2e%2e%2fkeys.mp4", "..%2fkeys.mp4", "a%00.mp4", "A.mp4",
     "camera 0.mp4", "camera-0.exe", "camera-0.mp4.exe", ".hidden.mp4", "x" * 41 + ".mp4",
     "camera-0", "%2fetc%2fpasswd.mp4"],
)  # fmt: skip
def test_a_bad_name_is_refused_and_nothing_is_written(client, tmp_path, name):
    _record(client)
    sid = start_session(client)
    r = client.put(f"/sessions/{sid}/media/{name}", content=CLIP, headers=VIDEO)
    # 422 from the name's pattern; 404/405/400 where the client or router resolved ".." or "/"
    assert r.status_code in (400, 404, 405, 422), (name, r.status_code)
    assert _files(tmp_path) == []
    assert not (tmp_path / "keys.mp4").exists() and not (tmp_path / "media" / "keys.mp4").exists()


def test_a_path_separator_in_the_name_never_leaves_the_media_folder(client, tmp_path):
    _record(client)
    sid = start_session(client)
    for path in (f"/sessions/{sid}/media/../../escape.mp4", f"/sessions/{sid}/media/a/b.mp4"):
        assert client.put(path, content=CLIP, headers=VIDEO).status_code in (400, 404, 405)
    assert [p for p in tmp_path.rglob("*.mp4")] == []
    assert _put(client, sid, "camera-0.mp4").status_code == 201  # the control: a good name


@pytest.mark.parametrize(
    "content_type, status",
    [(None, 415), ("text/plain", 415), ("application/json", 415), ("video/webm", 415),
     ("audio/wav", 422), ("video/x-matroska", 422), ("video/mp4; codecs=avc1", 201)],
)  # fmt: skip
def test_the_content_type_must_be_a_recording_that_fits_the_name(
    client, tmp_path, content_type, status
):
    _record(client)
    sid = start_session(client)
    headers = dict(ROBOT) if content_type is None else {**ROBOT, "Content-Type": content_type}
    r = _put(client, sid, "camera-0.mp4", headers=headers)
    assert r.status_code == status, r.text
    assert _files(tmp_path) == ([f"{sid}/camera-0.mp4"] if status == 201 else [])


def test_a_half_written_upload_left_by_a_crash_is_removed_at_start(make_client, tmp_path):
    incoming = tmp_path / "media" / "incoming"
    incoming.mkdir(parents=True)
    (incoming / "tmpab12.part").write_bytes(b"half of a recording")
    client = make_client()
    assert list(incoming.iterdir()) == []
    _record(client)
    sid = start_session(client)
    assert _put(client, sid, "camera-0.mp4").status_code == 201
    stored = tmp_path / "media" / sid / "camera-0.mp4"
    assert stored.stat().st_mode & 0o077 == 0 and stored.parent.stat().st_mode & 0o077 == 0


def test_an_empty_recording_is_refused(client, tmp_path):
    _record(client)
    sid = start_session(client)
    r = _put(client, sid, "camera-0.mp4", b"")
    assert r.status_code == 422 and "empty" in r.json()["detail"][0]["msg"]
    assert _files(tmp_path) == []


# --- erasure and retention remove the files -----------------------------------------


def test_erasure_deletes_the_recordings_from_disk_and_the_database(client, db_url, tmp_path):
    _record(client)
    sid, other = start_session(client), start_session(client, "st-2")
    _record(client, "st-2")
    assert _put(client, sid, "camera-0.mp4").status_code == 201
    assert _put(client, sid, "audio.m4a", b"a" * 50, AUDIO).status_code == 201
    assert _files(tmp_path) == [f"{sid}/audio.m4a", f"{sid}/camera-0.mp4"]
    r = client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN)
    assert r.status_code == 200 and r.json()["deleted"]["media_files"] == 2
    assert _files(tmp_path) == [] and not (tmp_path / "media" / sid).exists()
    assert count_rows(db_url, MediaFile) == 0
    assert client.get(f"/admin/sessions/{sid}/media", headers=ADMIN).status_code == 404
    audit = client.get("/admin/audit", headers=ADMIN).json()[0]
    assert audit["action"] == "erase" and sid not in str(audit)
    assert client.get(f"/admin/sessions/{other}/media", headers=ADMIN).json() == []


def test_erasure_by_time_window_deletes_the_recordings_too(client, tmp_path):
    _record(client)
    sid = start_session(client)
    assert _put(client, sid, "camera-0.mp4").status_code == 201
    around = dt.datetime.now(dt.UTC).isoformat()
    r = client.post("/admin/erase", json={"around": around, "minutes": 5}, headers=ADMIN)
    assert r.json()["deleted"]["media_files"] == 1
    assert _files(tmp_path) == []


def test_retention_purge_deletes_old_recordings_and_keeps_new_ones(client, db_url, tmp_path):
    _record(client)
    old, new = start_session(client), start_session(client, "st-1")
    assert _put(client, old, "camera-0.mp4").status_code == 201
    assert _put(client, new, "camera-0.mp4").status_code == 201
    engine = create_engine(db_url)
    with engine.begin() as conn:  # the old session started 40 days ago
        long_ago = dt.datetime.now(dt.UTC) - dt.timedelta(days=40)
        conn.execute(update(Session).where(Session.id == old).values(started_at=long_ago))
    engine.dispose()
    r = client.post("/admin/purge", json={"retention_days": 30}, headers=ADMIN)
    assert r.status_code == 200 and r.json()["deleted"]["media_files"] == 1
    assert _files(tmp_path) == [f"{new}/camera-0.mp4"]
    assert count_rows(db_url, MediaFile) == 1


def test_an_upload_after_its_session_was_erased_is_refused_and_leaves_nothing(client, tmp_path):
    _record(client)
    sid = start_session(client)
    client.post("/admin/erase", json={"session_id": sid}, headers=ADMIN)
    assert _put(client, sid, "camera-0.mp4").status_code == 404
    assert _files(tmp_path) == []


# --- privacy in the log -------------------------------------------------------------


def test_a_failing_upload_logs_nothing_of_the_recording(client, caplog, monkeypatch):
    secret = b"Erika Mustermann-4711"
    _record(client)
    sid = start_session(client)
    service = client.app.state.service

    def broken(tmp, session_id, name):
        raise OSError(f"disk trouble with {tmp.read_bytes()!r}")  # a message quoting the bytes

    monkeypatch.setattr(service.media, "place", broken)
    caplog.set_level(logging.DEBUG)
    r = _put(client, sid, "camera-0.mp4", secret * 10)
    assert r.status_code == 500 and "logged as" in r.json()["detail"]
    assert caplog.records, "the failure path logged nothing at all"
    assert "Erika" not in caplog.text and "4711" not in caplog.text
    assert "OSError" in caplog.text
    assert list(service.media.incoming.iterdir()) == []  # the temporary file is gone


# --- against a real uvicorn: streaming, a stalled upload ------------------------------


def _live_session(base: str) -> str:
    with httpx.Client(base_url=base, timeout=30) as c:
        body = {"station_id": "st-1", "video": True, "audio": True}
        assert c.put("/admin/recording", json=body, headers=ADMIN).status_code == 200
        assert c.post("/consent", json={"station_id": "st-1"}, headers=ROBOT).status_code == 201
        return c.post("/sessions", json={"station_id": "st-1"}, headers=ROBOT).json()["session_id"]


def test_a_large_upload_is_streamed_to_disk_not_held_in_memory(live_server, tmp_path):
    base = live_server()
    sid = _live_session(base)
    chunk, n = bytes(range(256)) * 256, 1024  # 64 KiB x 1024 = 64 MiB, sent as it is made
    expected = hashlib.sha256()
    for _ in range(n):
        expected.update(chunk)

    def body():
        for _ in range(n):
            yield chunk

    tracemalloc.start()
    try:
        with httpx.Client(base_url=base, timeout=60) as c:
            r = c.put(f"/sessions/{sid}/media/camera-0.mp4", content=body(), headers=VIDEO)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert r.status_code == 201, r.text
    assert r.json()["bytes"] == n * len(chunk) and r.json()["sha256"] == expected.hexdigest()
    assert (tmp_path / "media" / sid / "camera-0.mp4").stat().st_size == n * len(chunk)
    print(f"server and client peak: {peak / 2**20:.1f} MiB for 64 MiB streamed")
    assert peak < 16 * 2**20, f"peak {peak / 2**20:.1f} MiB for a 64 MiB upload"


def test_a_stalled_upload_is_cut_off_with_408_and_leaves_nothing(live_server, db_url, tmp_path):
    base = live_server(body_timeout_s=1.0)
    sid = _live_session(base)
    host, port = urlsplit(base).hostname, urlsplit(base).port
    with socket.create_connection((host, port), timeout=10) as sock:
        sock.sendall(
            f"PUT /sessions/{sid}/media/camera-0.mp4 HTTP/1.1\r\nHost: {host}\r\n"
            f"X-API-Key: {ROBOT['X-API-Key']}\r\nContent-Type: video/mp4\r\n"
            "Content-Length: 100000\r\n\r\n".encode()
            + b"x" * 1000
        )
        answer = b""
        while chunk := sock.recv(4096):  # b"" once the server closed the connection
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 408") and b"no byte of the recording for 1 s" in answer
    assert _files(tmp_path) == [] and count_rows(db_url, MediaFile) == 0
