"""Several cameras: the decision camera and the others on their own threads."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

import numpy as np
import pytest
from runtime_helpers import CARPHONE

from sayhi.errors import ConfigError
from sayhi.runtime._cameras import MultiSource, OtherCamera
from sayhi.runtime.sources import Frame


def _grid(n, *, fail_at=None):
    """``frames`` of a file on the 10 fps grid: n frames, an error at frame ``fail_at``."""

    def frames():
        for k in range(n):
            if k == fail_at:
                raise OSError("unplugged")
            rgb = np.full((4, 4, 3), k, dtype=np.uint8)
            yield k / 10, rgb

    return frames


class _Decision:
    realtime = False
    name = "decision"

    def __init__(self, n):
        self._it = iter([Frame(k / 10, np.zeros((4, 4, 3), np.uint8)) for k in range(n)])

    def start(self):
        pass

    def read(self):
        return next(self._it, None)

    def close(self):
        pass


def test_a_file_run_as_fast_as_possible_gets_the_other_cameras_frame_of_the_same_time():
    present = lambda rgb, t: bool(rgb[0, 0, 0] >= 5)  # noqa: E731 "somebody" from frame 5
    other = OtherCamera("b.mp4", _grid(20), presence=present, paced=False, notice=print)
    source = MultiSource(_Decision(10), [other])
    source.start()
    frames = list(iter(source.read, None))
    source.close()
    assert [f.t for f in frames] == [k / 10 for k in range(10)]
    assert [f.others[0].t for f in frames] == [f.t for f in frames]
    assert [int(f.others[0].rgb[0, 0, 0]) for f in frames] == list(range(10))
    assert [f.others[0].present for f in frames] == [k >= 5 for k in range(10)]


def test_a_failing_camera_is_noted_once_and_the_decision_camera_goes_on():
    notes = []
    other = OtherCamera("camera 2", _grid(20, fail_at=3), paced=False, notice=notes.append)
    source = MultiSource(_Decision(8), [other])
    source.start()
    frames = list(iter(source.read, None))
    source.close()
    assert len(frames) == 8  # every decision frame
    assert [len(f.others) for f in frames][:3] == [1, 1, 1]
    assert all(f.others == () for f in frames[3:])
    assert len(notes) == 1 and "camera 2 failed (OSError: unplugged)" in notes[0]


def test_a_shorter_other_file_ends_without_stopping_the_decision_camera():
    other = OtherCamera("short.mp4", _grid(3), paced=False, notice=print)
    source = MultiSource(_Decision(6), [other])
    source.start()
    frames = list(iter(source.read, None))
    source.close()
    assert len(frames) == 6
    assert [f.others[0].t for f in frames] == [0.0, 0.1, 0.2, 0.2, 0.2, 0.2]  # its last frame


def test_a_paced_camera_gives_its_newest_frame_without_waiting():
    gate = threading.Event()

    def frames():
        yield 0.0, np.zeros((2, 2, 3), np.uint8)
        gate.wait(5)
        yield 0.5, np.ones((2, 2, 3), np.uint8)

    other = OtherCamera("camera 1", frames, paced=True, notice=print)
    other.start()
    for _ in range(100):
        if other.at(0.0) is not None:
            break
        threading.Event().wait(0.01)
    assert other.at(10.0).t == 0.0  # never waits for a newer one
    gate.set()
    other.close()


def test_several_inputs_of_one_kind_are_kept_in_order(tmp_path):
    from sayhi.runtime import StationOptions
    from sayhi.runtime._launch import LaunchOptions

    lab = StationOptions(consent="always")
    o = LaunchOptions(model=tmp_path, video=[tmp_path / "a.mp4", tmp_path / "b.mp4"], station=lab)
    assert o.video == (tmp_path / "a.mp4", tmp_path / "b.mp4")
    assert LaunchOptions(model=tmp_path, camera="0", station=lab).camera == ("0",)
    with pytest.raises(ConfigError, match="exactly one input"):
        LaunchOptions(model=tmp_path, camera=("0",), video=(tmp_path / "a.mp4",), station=lab)


def _black_video(path, seconds=4.0):
    import av

    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=10)
        stream.width, stream.height, stream.pix_fmt = 320, 240, "yuv420p"
        for _ in range(int(seconds * 10)):
            frame = av.VideoFrame.from_ndarray(np.zeros((240, 320, 3), np.uint8), format="rgb24")
            out.mux(stream.encode(frame))
        out.mux(stream.encode(None))
    return path


def _run(args, timeout=300):
    return subprocess.run([sys.executable, "-m", "sayhi.cli", "run", *args],
                          capture_output=True, text=True, timeout=timeout)  # fmt: skip


def test_a_person_seen_by_another_camera_opens_a_session(tiny_model, tmp_path):
    # the decision camera films an empty room; the second camera sees the man (carphone)
    black = _black_video(tmp_path / "empty.mp4")
    log = tmp_path / "log"
    proc = _run(["--model", str(tiny_model), "--video", str(black), "--video", str(CARPHONE),
                 "--greeting", "Hallo!", "--log", str(log), "--presence", "mediapipe"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "1 session(s)" in proc.stderr
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    lines = [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]
    decisions = [x["data"] for x in lines if x["type"] == "timing_decision"]
    assert len(decisions) >= 30  # open within the first second, kept by the second camera
    ends = [x["data"] for x in lines if x["type"] == "session_end"]
    assert ends[0]["t"] >= 3.0 and not any(x["type"] == "presence" for x in lines)
    assert json.loads((folder / "meta.json").read_text())["source"] == f"{black} + {CARPHONE}"


def test_the_empty_room_alone_opens_no_session(tiny_model, tmp_path):  # the control
    black = _black_video(tmp_path / "empty.mp4")
    proc = _run(["--model", str(tiny_model), "--video", str(black), "--log", str(tmp_path / "l"),
                 "--presence", "mediapipe"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "0 session(s)" in proc.stderr


def test_a_missing_other_video_is_refused_before_anything_opens(tiny_model, tmp_path):
    proc = _run(["--model", str(tiny_model), "--video", str(CARPHONE), "--video",
                 str(tmp_path / "nope.mp4"), "--log", str(tmp_path / "l")])  # fmt: skip
    assert proc.returncode != 0
    assert "nope.mp4' does not exist" in proc.stderr and "Traceback" not in proc.stderr



def test_another_file_in_real_time_keeps_to_the_clock_however_slow_its_consumer():
    import time

    import av

    from sayhi.runtime._cameras import video_frames

    with av.open(str(CARPHONE)) as c:
        n_frames = sum(1 for _ in c.decode(video=0))  # 4 s at 30 fps
    served = []
    for t, _ in video_frames(CARPHONE, realtime=True)():
        time.sleep(0.3)  # a detector much slower than the frames come
        served.append(t)
    # late frames were skipped, not queued up behind the clock (the old way served them all)
    assert len(served) < n_frames / 2
    assert served == sorted(served) and served[-1] > 3.5  # the file still plays to its end
