"""The whole loop: replays and the carphone clip through sources, station, console robot, logs."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from runtime_helpers import CARPHONE, FlakyRobot, visitor_script

from sayhi.cli import main
from sayhi.errors import VideoError
from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._console import ConsoleRobot, parse_script
from sayhi.runtime._launch import LaunchOptions, build_loop
from sayhi.runtime.sources import ReplaySource
from sayhi.schema import N_FEATURES


def _spans(dataset, ids=None):
    src = ReplaySource(dataset, ids)
    for _ in iter(src.read, None):
        pass
    return src.spans


def _log(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]


def _sessions(log_root: Path) -> list[Path]:
    folders = [p for p in log_root.iterdir() if (p / "session.jsonl").is_file()]
    return sorted(folders, key=lambda p: _log(p)[1]["data"]["at"])


def _replay(dataset, model, log, script, *, robot=None, out=None, **kw):
    station = StationOptions(consent="always", **kw.pop("station", {}))
    o = LaunchOptions(model=model, replay=dataset, robot=f"console:{script}", log=log,
                      station=station, **kw)  # fmt: skip
    notices = []
    loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append, robot=robot,
                      robot_options={"out": out or io.StringIO()})  # fmt: skip
    return loop, notices


def test_replayed_interactions_become_one_recorded_session_each(sim_dataset, replayed):
    spans, summary = replayed.spans, replayed.summary
    sessions = _sessions(replayed.log)
    assert len(sessions) == len(spans) == 10 == len(summary.sessions)
    assert {r for _, r in summary.sessions} <= {"user_left", "person_lost"}
    for folder, (iid, _t0, meta) in zip(sessions, spans, strict=True):
        log = _log(folder)
        types = [x["type"] for x in log]
        assert types[:2] == ["state", "session_start"] and types[-1] == "session_end"
        decisions = [x["data"] for x in log if x["type"] == "timing_decision"]
        # every frame of the session was decided on, and its features kept, in order
        assert [d["frame"] for d in decisions] == list(range(len(decisions)))
        rows = np.fromfile(folder / "features.f32", dtype=np.float32).reshape(-1, N_FEATURES)
        assert len(rows) == len(decisions) >= meta["n_frames"] - 5
        # the session starts a few frames in (presence confirmed, consent) and runs
        # into the gap of nobody after the visitor until the person counts as lost
        original = ReplaySource(sim_dataset).ds.interaction(iid).features
        (k,) = [k for k in range(12) if np.array_equal(original[k], rows[0])]
        n = len(original) - k
        assert np.array_equal(rows[:n], original[k:]) and not rows[n:].any()
        # lost 3 s after the visitor was last detected (the simulator's visitors may
        # walk out of view in the last frames of their interaction)
        detected = np.asarray(ReplaySource(sim_dataset).ds.interaction(iid).detected).any(axis=1)
        last_seen = int(np.flatnonzero(detected[k:])[-1])
        assert 25 <= len(rows) - last_seen <= 35
        commits = [x["data"] for x in log if x["type"] == "commit"]
        greetings = [x["data"] for x in log if x["type"] == "greeting"]
        if greetings:
            assert commits and commits[0]["t"] <= greetings[0]["t"] + 1e-9
    printed = replayed.printed
    assert "[robot" in printed and "say 'Hallo!'" in printed
    # a visitor heard before any greeting was greeted back (opener user), else the robot opened
    openers = []
    for folder in sessions:
        first = [x for x in _log(folder) if x["type"] in ("heard", "greeting")][:2]
        if first:
            assert first[0]["type"] == "greeting" or first[1]["type"] == "greeting"
            greeting = first[0] if first[0]["type"] == "greeting" else first[1]
            assert greeting["data"]["opener"] == (
                "user" if first[0]["type"] == "heard" else "robot"
            )
            openers.append(greeting["data"]["opener"])
    assert "user" in openers and "robot" in openers


def test_the_carphone_clip_runs_end_to_end_from_the_command_line(tiny_model, tmp_path):
    # A process of its own, as a user runs it. (In one pytest process, MediaPipe used
    # again after another test trained darts' BlockRNN was killed by SIGPROF: MediaPipe's
    # SIGPROF timers and Lightning's signal restore, see runtime/_process.py; a station
    # ignores SIGPROF, a test process only once something calls ignore_sigprof.)
    import subprocess
    import sys

    log = tmp_path / "log"
    args = ["run", "--video", str(CARPHONE), "--model", str(tiny_model), "--greeting", "Hallo!",
            "--log", str(log), "--record-video", "--blur-faces"]  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "sayhi.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "40 frames, 1 session(s)" in proc.stderr
    assert "[robot" in proc.stdout
    (folder,) = _sessions(log)
    entries = _log(folder)
    decisions = [x for x in entries if x["type"] == "timing_decision"]
    rows = np.fromfile(folder / "features.f32", dtype=np.float32).reshape(-1, N_FEATURES)
    assert len(decisions) == len(rows) >= 30
    assert rows[:, :132].any()  # MediaPipe found the man's pose
    assert (folder / "camera-0.mp4").stat().st_size > 0
    assert [x["data"]["reason"] for x in entries if x["type"] == "session_end"] == ["person_lost"]


def test_blurred_frames_hide_the_face_but_keep_the_rest():
    from sayhi.features.video import VideoReader
    from sayhi.runtime.recording import blur_faces
    from sayhi.schema import FACE_SLICE

    with VideoReader(CARPHONE) as video:
        _, _, rgb = next(iter(video))
    row = np.zeros(N_FEATURES, dtype=np.float32)
    face = np.zeros((468, 3), dtype=np.float32)
    face[:, 0] = np.linspace(0.4, 0.6, 468)
    face[:, 1] = np.linspace(0.3, 0.5, 468)
    row[FACE_SLICE] = face.reshape(-1)
    out = blur_faces(rgb, row)
    h, w = rgb.shape[:2]
    inside = (slice(int(0.35 * h), int(0.45 * h)), slice(int(0.45 * w), int(0.55 * w)))
    assert np.abs(out[inside].astype(int) - rgb[inside]).mean() > 1.0
    assert np.array_equal(out[: int(0.1 * h)], rgb[: int(0.1 * h)])


def test_a_robot_that_drops_mid_session_is_retried_and_never_talked_through(
    sim_dataset, tiny_model, tmp_path
):
    spans = _spans(sim_dataset, ["sim-0000"])
    script = visitor_script(spans, tmp_path / "visitor.txt")
    from sayhi.runtime import Clock

    clock = Clock(media=True)
    console = ConsoleRobot(parse_script(script.read_text()), clock=clock, out=io.StringIO())
    t0 = spans[0][1]
    robot = FlakyRobot(console, clock, t0 + 2.0, t0 + 8.0)
    loop, notices = _replay(sim_dataset, tiny_model, tmp_path / "log", script, robot=robot,
                            interactions=("sim-0000",))  # fmt: skip
    loop.clock = clock
    loop.options = type(loop.options)(robot_retry_s=0.0)
    loop.run()
    assert robot.failures >= 1
    assert any("robot unreachable" in n for n in notices)
    assert any("robot reachable again" in n for n in notices)
    down = [a for a in console.actions if t0 + 2.0 <= a[0] < t0 + 8.0]
    assert down == []  # nothing reached the robot while it was down
    (folder,) = _sessions(tmp_path / "log")
    states = [x["data"]["connected"] for x in _log(folder) if x["type"] == "robot"]
    assert states == [False, True]


class _StoppingSource:
    """A replay that raises like a camera that stops delivering frames after ``n`` frames."""

    def __init__(self, inner, n):
        self.inner, self.n, self.realtime = inner, n, False

    def start(self):
        self.inner.start()

    def read(self):
        self.n -= 1
        if self.n < 0:
            raise VideoError("camera 0 stopped delivering frames")
        return self.inner.read()

    def close(self):
        self.inner.close()


def test_a_camera_that_stops_mid_session_ends_the_session_and_leaves_the_robot_safe(
    sim_dataset, tiny_model, tmp_path
):
    script = tmp_path / "empty.txt"
    script.write_text("")
    out = io.StringIO()
    loop, _ = _replay(sim_dataset, tiny_model, tmp_path / "log", script, out=out,
                      interactions=("sim-0001",))  # fmt: skip
    loop.source = _StoppingSource(loop.source, 40 + 60)  # 4 s gap, then 6 s of the visitor
    with pytest.raises(VideoError, match="stopped delivering frames"):
        loop.run()
    (folder,) = _sessions(tmp_path / "log")
    end = [x["data"] for x in _log(folder) if x["type"] == "session_end"]
    assert [e["reason"] for e in end] == ["person_lost"]
    assert "led (0, 0, 0)" in out.getvalue().splitlines()[-1]


@pytest.mark.parametrize("args, message", [
    (["--camera", "97"], "camera 97 could not be opened"),
    (["--video", "missing.mp4"], "video 'missing.mp4' does not exist"),
    (["--replay", "nowhere"], "nowhere"),
    (["--video", str(CARPHONE), "--consent", "server"], "--consent server needs --server"),
    (["--video", str(CARPHONE), "--robot", "telnet://x"], "unknown robot 'telnet://x'"),
    (["--video", str(CARPHONE), "--presence", "yolo"], "needs --yolo-weights"),
    (["--video", str(CARPHONE), "--presence", "yolo", "--yolo-weights", "none.pt"],
     "YOLO weights 'none.pt' do not exist"),
    (["--video", str(CARPHONE), "--blur-faces"], "--blur-faces only goes with --record-video"),
    (["--video", str(CARPHONE), "--view", "--server", "http://127.0.0.1:9"],
     "--view is for a robot without a back-end"),
    (["--video", str(CARPHONE), "--view", "--viewer-key", "short"], "16 characters"),
])  # fmt: skip
def test_bad_input_is_one_line_and_exit_2(args, message, tiny_model, tmp_path, capsys,
                                          monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    code = main(["run", "--model", str(tiny_model), "--greeting", "Hi", *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("error: ") and message in err[-1]
    assert not (tmp_path / "sayhi-run").exists() or not any((tmp_path / "sayhi-run").iterdir())


def test_a_model_of_another_schema_is_refused(tiny_model, tmp_path, capsys):
    import shutil

    other = tmp_path / "other"
    shutil.copytree(tiny_model, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["schema_id"] = "mediapipe-other-1"
    (other / "manifest.json").write_text(json.dumps(manifest))
    code = main(["run", "--model", str(other), "--video", str(CARPHONE), "--greeting", "Hi",
                 "--log", str(tmp_path / "log")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and err.startswith("error: ") and "schema" in err


def test_a_malformed_console_script_names_the_line(tiny_model, tmp_path, capsys):
    script = tmp_path / "s.txt"
    script.write_text("1.0 Hallo\nsoon Tschüss\n")
    code = main(["run", "--model", str(tiny_model), "--video", str(CARPHONE), "--greeting", "Hi",
                 "--robot", f"console:{script}", "--log", str(tmp_path / "log")])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert code == 2 and "line 2" in err and "SECONDS [LANG] WORDS" in err


def test_the_console_robot_hears_only_while_listening():
    t = [0.0]
    robot = ConsoleRobot(parse_script("1.0 [de] Hallo du\n5.0 Wo ist das Café"), clock=lambda: t[0],
                         out=io.StringIO())  # fmt: skip
    robot.connect()
    kinds = []
    for k in range(100):
        t[0] = k / 10
        if k == 52:
            robot.listen()  # mid-utterance: the rest is caught
        kinds += [(e.kind, e.text) for e in robot.poll()]
    assert kinds == [("user_speaking", ""), ("user_silent", ""), ("user_speaking", ""),
                     ("heard", "Wo ist das Café"), ("user_silent", "")]  # fmt: skip


class _SlowOnce:
    """A policy that takes ``seconds`` once, at frame ``at`` of its session (a slow frame)."""

    def __init__(self, inner, at, seconds):
        self.inner, self.at, self.seconds, self.k = inner, at, seconds, 0

    def reset(self):
        self.inner.reset()

    def step(self, row):
        import time

        self.k += 1
        if self.k == self.at:
            time.sleep(self.seconds)
        return self.inner.step(row)


def test_the_real_time_loop_keeps_its_deadlines_and_drops_a_slow_frame_s_successors(
    sim_dataset, tiny_model, tmp_path
):
    import time

    script = tmp_path / "empty.txt"
    script.write_text("")
    loop, notices = _replay(sim_dataset, tiny_model, tmp_path / "log", script,
                            interactions=("sim-0002",), realtime=True)  # fmt: skip
    loop.station.policy = _SlowOnce(loop.station.policy, at=5, seconds=0.45)
    loop.options = type(loop.options)(max_frames=80, latency_every_s=0.5)
    start = time.monotonic()
    summary = loop.run()
    wall = time.monotonic() - start
    assert summary.frames == 80
    assert summary.overruns >= 1 and summary.dropped >= 3  # 0.45 s late: 3-4 deadlines missed
    # 80 frames processed plus the dropped ones make the 10 fps of wall time, no drift
    assert abs((summary.frames + summary.dropped) / 10 - wall) < 0.6
    (folder,) = _sessions(tmp_path / "log")
    latency = [x["data"] for x in _log(folder) if x["type"] == "latency"]
    assert latency and max(x["overruns"] for x in latency) >= 1
    ts = [x["data"]["t"] for x in _log(folder) if x["type"] == "timing_decision"]
    assert all(b > a for a, b in zip(ts, ts[1:], strict=False))  # strictly increasing
    assert any("overrun" in n for n in notices)


def test_without_greeting_the_type_classifier_is_used_or_its_absence_named(tiny_model, tmp_path,
                                                                          capsys):  # fmt: skip
    import importlib.util

    args = ["run", "--model", str(tiny_model), "--video", str(CARPHONE), "--log", str(tmp_path)]
    if importlib.util.find_spec("sayhi.models.greeting") is None:
        assert main(args) == 2
        assert "give a fixed greeting with --greeting TEXT" in capsys.readouterr().err
    else:  # in a process of its own (see the carphone test)
        import subprocess
        import sys

        proc = subprocess.run([sys.executable, "-m", "sayhi.cli", *args], capture_output=True,
                              text=True, timeout=300)  # fmt: skip
        assert proc.returncode == 0, proc.stderr[-3000:]
