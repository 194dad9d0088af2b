"""The loop against a real ``sayhi serve`` on 127.0.0.1: consent, what reached it, outages, erasure."""

from __future__ import annotations

import io
import json
from collections import Counter
from pathlib import Path

import pytest
from runtime_helpers import ADMIN_KEY, ROBOT_KEY, Serve, free_port, visitor_script

from sayhi.cli import main
from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._launch import LaunchOptions, build_loop
from sayhi.runtime.sources import ReplaySource
from sayhi.schema import PARTS

STATION = "bonn-1"


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    server = Serve(tmp_path_factory.mktemp("serve")).start()
    yield server
    server.stop()


def _spans(dataset, ids):
    src = ReplaySource(dataset, ids)
    for _ in iter(src.read, None):
        pass
    return src.spans


def _loop(dataset, model, log, script, server_url, ids, *, source_wrap=None, **station):
    o = LaunchOptions(
        model=model,
        replay=dataset,
        interactions=tuple(ids),
        robot=f"console:{script}",
        log=log,
        server=server_url,
        robot_key=ROBOT_KEY,
        station=StationOptions(**{"station_id": STATION, "consent": "server", **station}),
    )
    notices: list[str] = []
    out = io.StringIO()
    loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append,
                      robot_options={"out": out})  # fmt: skip
    if source_wrap:
        loop.source = source_wrap(loop.source)
    return loop, notices, out


def _local(log: Path):
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    return folder, [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]


def _user_opened(dataset):
    from sayhi.data import open_dataset

    ds = open_dataset(dataset)
    return [r["interaction_id"] for _, r in ds.manifest.iterrows() if r["opener"] == "user"][:1]


def test_without_consent_the_visitor_hears_the_reminder_and_nothing_is_stored(
    serve, sim_dataset, tiny_model, tmp_path
):
    ids = _user_opened(sim_dataset)
    script = visitor_script(_spans(sim_dataset, ids), tmp_path / "v.txt")
    before = serve.client(ADMIN_KEY).get("/admin/stats").json()
    loop, _, out = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids,
                         reminder_interval_s=5.0)  # fmt: skip
    summary = loop.run()
    assert summary.sessions == []
    printed = out.getvalue()
    assert printed.count("Datenschutz") >= 2 and "] listen" not in printed
    assert not any((tmp_path / "log").iterdir())  # no session folder, no frame, no feature
    after = serve.client(ADMIN_KEY).get("/admin/stats").json()
    assert after["sessions"] == before["sessions"] and after["events"] == before["events"]


def test_with_consent_every_record_reaches_the_back_end_once(serve, sim_dataset, tiny_model,
                                                             tmp_path):  # fmt: skip
    ids = _user_opened(sim_dataset)
    script = visitor_script(_spans(sim_dataset, ids), tmp_path / "v.txt",
                            text="Hallo! Wann habt ihr geöffnet?")  # fmt: skip
    robot = serve.client()
    assert robot.post("/consent", json={"station_id": STATION}).status_code == 201  # buzzer
    loop, notices, out = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids)
    summary = loop.run()
    assert len(summary.sessions) == 1
    folder, local = _local(tmp_path / "log")
    sid = folder.name
    assert summary.sessions[0][0] == sid
    session = robot.get(f"/sessions/{sid}").json()
    assert session["end_reason"] == summary.sessions[0][1]
    events = robot.get(f"/sessions/{sid}/events").json()
    utterances = robot.get(f"/sessions/{sid}/utterances").json()
    local_events = [x for x in local if x["type"] != "utterance"]
    assert Counter(e["type"] for e in events) == Counter(x["type"] for x in local_events)
    refs = [e["data"].get("client_ref") or e.get("client_ref") for e in events]
    assert len(set(refs)) == len(refs) == len(local_events)  # none lost, none twice
    said = [(u["speaker"], u["text"]) for u in utterances if u["source"] in (None, "robot")]
    assert said == [
        (x["data"]["speaker"], x["data"]["text"])
        for x in local
        if x["type"] == "utterance" and not x["data"]["answer"]
    ]
    answered = [
        x["data"]["text"] for x in local if x["type"] == "utterance" and x["data"]["answer"]
    ]
    answers = [u for u in utterances if u["source"] not in (None, "robot")]
    assert answered == [u["text"] for u in answers][: len(answered)]
    if any(s == "user" for s, _ in said):  # the robot was listening in time
        assert answers and answers[0]["intent"] == "opening_hours"
        assert f"say {answers[0]['text']!r}" in out.getvalue()  # the answer was said
    assert (folder / "sent").read_text().strip() == str(len(local))


class _Outage:
    """Stops the server at one clock time of the replay; starts it again at another, once
    ``noticed()`` (the replay runs as fast as possible: without that wait the outage could
    be over before the robot's sender has tried to reach the server)."""

    def __init__(self, inner, serve, stop_at, start_at, noticed):
        self.inner, self.serve = inner, serve
        self.stop_at, self.start_at, self.noticed = stop_at, start_at, noticed
        self.realtime = False

    def start(self):
        self.inner.start()

    def read(self):
        import time

        frame = self.inner.read()
        if frame is not None and self.stop_at is not None and frame.t >= self.stop_at:
            self.stop_at = None
            self.serve.stop()
        if frame is not None and self.start_at is not None and frame.t >= self.start_at:
            self.start_at = None
            deadline = time.monotonic() + 30
            while not self.noticed() and time.monotonic() < deadline:
                time.sleep(0.05)
            self.serve.start()
        return frame

    def close(self):
        self.inner.close()


def _through_outage(serve, dataset, model, tmp_path, down_from: str, **station):
    """One visitor's interaction with the back-end down from ``down_from`` ("start": its
    first frame; "mid": 3 s in) until after the visitor spoke; what the log and the
    back-end then hold, and the notices and the robot's output."""
    ids = _user_opened(dataset)
    spans = _spans(dataset, ids)
    script = visitor_script(spans, tmp_path / "v.txt")
    t0, spoken = spans[0][1], spans[0][1] + spans[0][2]["utterance_s"]
    loop, notices, out = _loop(dataset, model, tmp_path / "log", script, serve.url, ids,
                               **station)  # fmt: skip
    down = lambda: any("unreachable" in n for n in notices)  # noqa: E731
    start = t0 if down_from == "start" else t0 + 3.0
    loop.source = _Outage(loop.source, serve, start, spoken + 1.0, down)
    loop.run()  # closing the loop waits for the sender to catch up
    folder, local = _local(tmp_path / "log")
    robot = serve.client()
    stored = {kind: robot.get(f"/sessions/{folder.name}{kind}").json()
              for kind in ("", "/events", "/utterances")}  # fmt: skip
    return local, stored, notices, out


def _user_words(local):
    return [x["data"]["text"] for x in local
            if x["type"] == "utterance" and x["data"]["speaker"] == "user"]  # fmt: skip


def test_a_back_end_down_mid_session_gets_everything_later_without_doubles(
    serve, sim_dataset, tiny_model, tmp_path
):
    try:
        serve.client().post("/consent", json={"station_id": STATION})
        local, stored, notices, _ = _through_outage(serve, sim_dataset, tiny_model, tmp_path,
                                                    "mid")  # fmt: skip
        assert any("unreachable" in n for n in notices)
        assert any("reachable again" in n for n in notices)
        assert [x["type"] for x in local].count("utterance") >= 1  # sent while it was down
        local_events = [x for x in local if x["type"] != "utterance"]
        refs = [e["data"].get("client_ref") or e.get("client_ref") for e in stored["/events"]]
        assert len(refs) == len(set(refs)) == len(local_events)
        assert [e["type"] for e in stored["/events"]] == [x["type"] for x in local_events]
        said = [u["text"] for u in stored["/utterances"] if u["speaker"] == "user"]
        assert said == _user_words(local)
        assert stored[""]["ended_at"] is not None
    finally:
        if serve.proc is None:
            serve.start()  # for the tests after this one


def test_with_consent_always_a_back_end_down_does_not_stop_the_session_it_gets_it_later(
    serve, sim_dataset, tiny_model, tmp_path
):
    try:
        local, stored, _, out = _through_outage(serve, sim_dataset, tiny_model, tmp_path,
                                                "start", consent="always")  # fmt: skip
        (start,) = [x for x in local if x["type"] == "session_start"]
        assert start["data"]["offline"] is True
        heard = _user_words(local)
        assert heard and "] say " in out.getvalue()  # the visitor was heard and answered
        assert stored[""]["ended_at"] is not None  # opened there with its id
        assert stored[""]["started_at"][:19] == start["data"]["at"][:19]
        assert [e["type"] for e in stored["/events"]] == [
            x["type"] for x in local if x["type"] != "utterance"]  # fmt: skip
        assert [u["text"] for u in stored["/utterances"] if u["speaker"] == "user"] == heard
    finally:
        if serve.proc is None:
            serve.start()


def test_a_back_end_that_is_down_from_the_start_means_no_session_and_a_quiet_robot(
    sim_dataset, tiny_model, tmp_path
):
    ids = _user_opened(sim_dataset)
    script = visitor_script(_spans(sim_dataset, ids), tmp_path / "v.txt")
    loop, notices, out = _loop(sim_dataset, tiny_model, tmp_path / "log", script,
                               f"http://127.0.0.1:{free_port()}", ids)  # fmt: skip
    summary = loop.run()
    assert summary.sessions == [] and "] say " not in out.getvalue()
    assert any("unreachable" in n for n in notices)
    assert not any((tmp_path / "log").iterdir())


def test_an_erased_session_is_removed_from_the_local_log_too(serve, sim_dataset, tiny_model,
                                                             tmp_path, capsys):  # fmt: skip
    ids = _user_opened(sim_dataset)
    script = visitor_script(_spans(sim_dataset, ids), tmp_path / "v.txt")
    serve.client().post("/consent", json={"station_id": STATION})
    loop, _, _ = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids)
    loop.run()
    folder, _ = _local(tmp_path / "log")
    r = serve.client(ADMIN_KEY).post("/admin/erase", json={"session_id": folder.name})
    assert r.status_code == 200, r.text
    code = main(["prune-sessions", str(tmp_path / "log"), "--server", serve.url,
                 "--robot-key", ROBOT_KEY])  # fmt: skip
    assert code == 0 and "1 session folder(s) deleted" in capsys.readouterr().out
    assert not folder.exists()
    assert serve.client().get(f"/sessions/{folder.name}").status_code == 404


def test_a_session_left_open_by_a_crash_is_ended_and_sent_on_the_next_start(
    serve, sim_dataset, tiny_model, tmp_path
):
    import uuid

    from sayhi.runtime import Record
    from sayhi.runtime.recording import SessionLog

    robot = serve.client()
    robot.post("/consent", json={"station_id": STATION})
    sid = robot.post("/sessions", json={"station_id": STATION}).json()["session_id"]
    log = SessionLog(tmp_path / "log")
    for k in range(3):
        log(Record("timing_decision", {"frame": k, "t": 0.1 * k, "action": "wait"}, sid))
    gone = str(uuid.uuid4())  # a session the back-end does not know (erased meanwhile)
    log(Record("session_start", {"t": 0.0}, gone))
    log.close()  # the run "crashed": no session_end in either
    ids = _user_opened(sim_dataset)
    script = tmp_path / "v.txt"
    script.write_text("")
    loop, notices, _ = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids)
    loop.run()
    assert robot.get(f"/sessions/{sid}").json()["end_reason"] == "person_lost"
    types = [e["type"] for e in robot.get(f"/sessions/{sid}/events").json()]
    assert types == ["timing_decision"] * 3 + ["session_end"]
    assert not (tmp_path / "log" / gone).exists()  # 404: erased there, so deleted here
    assert any("left open by an earlier run" in n for n in notices)


class _Dropout:
    """Blanks the detector for frames in [start, end) and runs ``at(t)`` hooks once."""

    def __init__(self, inner, start, end, hooks=()):
        self.inner, self.start_t, self.end_t = inner, start, end
        self.hooks = list(hooks)  # (t, callable)
        self.realtime = False

    def start(self):
        self.inner.start()

    def read(self):
        import dataclasses

        import numpy as np

        frame = self.inner.read()
        if frame is None:
            return None
        for hook in [h for h in self.hooks if frame.t >= h[0]]:
            self.hooks.remove(hook)
            hook[1]()
        if self.start_t <= frame.t < self.end_t:
            frame = dataclasses.replace(frame, detected=np.zeros(len(PARTS), dtype=bool))
        return frame

    def close(self):
        self.inner.close()


def _presence_calls(loop) -> list[tuple[float, bool]]:
    """Wrap the loop's back-end: every ``/presence`` the station sends, with the replay time."""
    sent: list[tuple[float, bool]] = []
    inner = loop.backend.call

    def call(c):
        if c.op == "presence":
            sent.append((loop.station._t, c.data["present"]))
        inner(c)

    loop.backend.call = call
    return sent


def test_presence_is_reported_debounced_and_never_false_before_anyone_appeared(
    serve, sim_dataset, tiny_model, tmp_path
):
    # the buzzer is pressed before the camera sees anyone; a false detection of two
    # frames in the empty room before the visitor (under confirm_frames) says nothing
    ids = _user_opened(sim_dataset)
    spans = _spans(sim_dataset, ids)
    t0 = spans[0][1]
    script = visitor_script(spans, tmp_path / "v.txt")
    serve.client().post("/consent", json={"station_id": STATION})

    class _Ghost(_Dropout):
        def read(self):
            import dataclasses

            import numpy as np

            frame = self.inner.read()
            if frame is not None and 1.0 <= frame.t < 1.2:
                frame = dataclasses.replace(frame, detected=np.ones(4, dtype=bool))
            return frame

    loop, _, _ = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids,
                       source_wrap=lambda s: _Ghost(s, 0, 0))  # fmt: skip
    sent = _presence_calls(loop)
    summary = loop.run()
    assert len(summary.sessions) == 1  # the buzzer's consent was still there for the visitor
    assert sent and sent[0][1] is True and sent[0][0] >= t0  # nothing before the visitor
    assert [p for _, p in sent] == [True]  # the session used the consent: nothing to end


def test_a_visitor_lost_for_a_moment_keeps_the_consent_given_meanwhile(
    serve, sim_dataset, tiny_model, tmp_path
):
    # no consent when the visitor arrives (reminded); the buzzer is pressed, then the
    # detector loses them for 1.2 s (under lost_after_s): no present:false, so the
    # server keeps the consent and the next presence report starts the session
    ids = _user_opened(sim_dataset)
    spans = _spans(sim_dataset, ids)
    t0 = spans[0][1]
    script = visitor_script(spans, tmp_path / "v.txt")
    client = serve.client()
    press = (t0 + 0.5, lambda: client.post("/consent", json={"station_id": STATION}))
    loop, _, out = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids,
                         source_wrap=lambda s: _Dropout(s, t0 + 0.6, t0 + 1.8, [press]))  # fmt: skip
    sent = _presence_calls(loop)
    summary = loop.run()
    assert [p for _, p in sent][:1] == [True] and sent[0][0] < t0 + 0.5  # reminded first
    assert all(p for _, p in sent)  # never false: the dropout was debounced
    assert len(summary.sessions) == 1
    assert "Datenschutz" in out.getvalue()
    (folder, local) = _local(tmp_path / "log")
    start = next(x for x in local if x["type"] == "session_start")["data"]["clock_t"]
    assert start >= t0 + 1.8  # the session began after the dropout, on the kept consent


def test_a_visitor_who_leaves_without_consent_is_reported_gone_once(
    serve, sim_dataset, tiny_model, tmp_path
):
    # reminded, never consented while there, gone: exactly one present:false, and
    # only lost_after_s after they were last seen (not at the first missed frame)
    ids = _user_opened(sim_dataset)
    spans = _spans(sim_dataset, ids)
    script = visitor_script(spans, tmp_path / "v.txt")
    loop, _, _ = _loop(sim_dataset, tiny_model, tmp_path / "log", script, serve.url, ids)
    sent = _presence_calls(loop)
    summary = loop.run()
    assert summary.sessions == []
    assert [p for _, p in sent].count(False) == 1 and sent[-1][1] is False
    end = spans[0][1] + spans[0][2]["n_frames"] / 10
    assert sent[-1][0] >= end  # only once the visitor had left (debounced)


def test_a_replay_does_not_wait_for_answers_from_a_back_end_known_to_be_down(tmp_path):
    # seen in the soak: a file run as fast as possible waited sync_timeout_s (15 s) every
    # frame for an answer a stopped back-end would never give (25 min for 10 s of visitors)
    import time

    from sayhi.runtime._machine import BackendCall
    from sayhi.runtime.backend import HttpBackend

    backend = HttpBackend(f"http://127.0.0.1:{free_port()}", ROBOT_KEY, STATION, tmp_path,
                          notice=lambda _: None)  # fmt: skip
    backend.call(BackendCall("start_session", {"give_consent": True}))
    backend.wait(30.0)  # the refused connection's failed reply
    assert [r.ok for r in backend.replies()] == [False]
    started = time.monotonic()
    backend.wait(60.0)  # nothing will come: it is down
    assert time.monotonic() - started < 30.0
    backend.close(timeout_s=0.0)


def test_plain_events_go_in_batches_and_utterances_and_ends_alone(tmp_path):
    from sayhi.runtime.backend import BATCH_LINES, _chunks

    kinds = ["timing_decision"] * (BATCH_LINES + 3) + ["utterance", "latency", "session_end"]
    path = tmp_path / "session.jsonl"
    lines = [json.dumps({"type": k, "n": n, "at": "x", "data": {}}) + "\n"
             for n, k in enumerate(kinds)]  # fmt: skip
    path.write_text("".join(lines) + '{"type": "lat')  # a line still being written
    chunks = list(_chunks(path, 0))
    assert [[x["type"] for x in run] for run, _ in chunks][1:] == [
        ["timing_decision"] * 3, ["utterance"], ["latency"], ["session_end"]]  # fmt: skip
    assert len(chunks[0][0]) == BATCH_LINES
    assert sum(size for _, size in chunks) == sum(len(x.encode()) for x in lines)
