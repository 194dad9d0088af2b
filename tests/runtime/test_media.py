"""Recording under consent: the writer thread, the back-end's switch, the uploads."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest
from runtime_helpers import CARPHONE

from sayhi.runtime._cameras import View
from sayhi.runtime._media import SessionMedia
from sayhi.runtime.backend import HttpBackend
from sayhi.runtime.sources import Frame
from sayhi.schema import N_FEATURES

KEY = "robot-key-for-tests"


class _FakeBackEnd:
    """The back-end's recording interface on 127.0.0.1 (the real one is the other half of
    issue 23): ``GET /stations/{id}/recording``, ``PUT /sessions/{id}/media/{name}``."""

    def __init__(self, recording=b'{"video": true, "audio": false}', put_statuses=(201,)):
        self.recording, self.put_statuses = recording, list(put_statuses)
        self.puts: list[tuple[str, str, bytes]] = []
        fake = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _answer(self, status, body=b""):
                self.send_response(status)
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self):
                if self.headers.get("X-API-Key") != KEY:
                    return self._answer(401)
                if self.path == "/stations/bonn-1/recording" and fake.recording is not None:
                    return self._answer(200, fake.recording)
                self._answer(500, b"boom")

            def do_PUT(self):
                body = self.rfile.read(int(self.headers["Content-Length"]))
                status = fake.put_statuses.pop(0) if len(fake.put_statuses) > 1 else \
                    fake.put_statuses[0]  # fmt: skip
                if status == 201:
                    fake.puts.append((self.path, self.headers["Content-Type"], body))
                self._answer(status)

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def backend_at(tmp_path):
    made = []

    def make(fake: _FakeBackEnd):
        notes: list[str] = []
        b = HttpBackend(fake.url, KEY, "bonn-1", tmp_path, notice=notes.append, timeout_s=2.0)
        made.append((b, fake))
        return b, notes

    yield make
    for b, fake in made:
        b.close(timeout_s=0)
        fake.close()


@pytest.mark.parametrize(("answer", "expected"), [
    (b'{"video": true, "audio": false}', {"video": True, "audio": False}),
    (b'{"video": true, "audio": true}', {"video": True, "audio": True}),
    (b'{"video": "yes"}', {"video": False, "audio": False}),  # not a bool: off
    (b"not json", {"video": False, "audio": False}),
    (None, {"video": False, "audio": False}),  # a 500
])  # fmt: skip
def test_the_recording_switch_is_read_and_anything_odd_is_off(backend_at, answer, expected):
    backend, _ = backend_at(_FakeBackEnd(recording=answer))
    assert backend.recording() == expected


def test_an_unreachable_back_end_means_recording_off(tmp_path):
    from runtime_helpers import free_port

    backend = HttpBackend(f"http://127.0.0.1:{free_port()}", KEY, "bonn-1", tmp_path,
                          notice=lambda _: None, timeout_s=0.5)  # fmt: skip
    try:
        assert backend.recording() == {"video": False, "audio": False}
    finally:
        backend.close(timeout_s=0)


def _media_file(tmp_path, name="camera-0.mp4", data=b"\x00\x00\x00\x18ftypmp42"):
    folder = tmp_path / "s-1"
    folder.mkdir(exist_ok=True)
    (folder / name).write_bytes(data)
    return folder / name


def _wait_until(cond, timeout_s=10.0):
    deadline = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.05)
    return cond()


def test_a_stored_upload_is_deleted_here(backend_at, tmp_path):
    backend, _ = backend_at(_FakeBackEnd(put_statuses=[201]))
    video, audio = _media_file(tmp_path), _media_file(tmp_path, "audio.m4a", b"m4a-bytes")
    backend.upload("s-1", [video, audio])
    assert _wait_until(lambda: not video.exists() and not audio.exists())
    assert backend.uploaded == 2


def test_the_upload_carries_the_bytes_and_the_content_type(backend_at, tmp_path):
    fake = _FakeBackEnd(put_statuses=[201])
    backend, _ = backend_at(fake)
    video = _media_file(tmp_path)
    data = video.read_bytes()
    backend.upload("s-1", [video, _media_file(tmp_path, "audio.m4a", b"aac")])
    assert _wait_until(lambda: len(fake.puts) == 2)
    assert fake.puts == [("/sessions/s-1/media/camera-0.mp4", "video/mp4", data),
                         ("/sessions/s-1/media/audio.m4a", "audio/mp4", b"aac")]  # fmt: skip


def test_a_refused_upload_is_deleted_and_said(backend_at, tmp_path):
    backend, notes = backend_at(_FakeBackEnd(put_statuses=[409]))
    video = _media_file(tmp_path)
    backend.upload("s-1", [video])
    assert _wait_until(lambda: not video.exists())
    assert any("refused camera-0.mp4" in n for n in notes) and backend.uploaded == 0


def test_a_too_big_upload_is_kept_and_said(backend_at, tmp_path):
    backend, notes = backend_at(_FakeBackEnd(put_statuses=[413]))
    video = _media_file(tmp_path)
    backend.upload("s-1", [video])
    assert _wait_until(lambda: any("413" in n for n in notes))
    assert video.exists()


def test_a_back_end_failing_for_a_while_gets_the_upload_later(backend_at, tmp_path):
    fake = _FakeBackEnd(put_statuses=[503, 503, 201])
    backend, notes = backend_at(fake)
    video = _media_file(tmp_path)
    backend.upload("s-1", [video])
    assert _wait_until(lambda: not video.exists())
    assert len(fake.puts) == 1 and any("unreachable" in n for n in notes)


def test_media_left_by_an_earlier_run_are_sent_at_the_next_start(backend_at, tmp_path):
    fake = _FakeBackEnd(put_statuses=[201])
    video = _media_file(tmp_path)
    (tmp_path / "s-1" / "session.jsonl").write_text("")
    backend, _ = backend_at(fake)
    backend.resume()
    assert _wait_until(lambda: not video.exists()) and len(fake.puts) == 1


# ------------------------------------------------------------------ the writer


def _frames(n, others=1):
    rng = np.random.default_rng(0)
    for k in range(n):
        rgb = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
        views = tuple(View(f"c{j}", k / 10, rgb, False) for j in range(1, others + 1))
        yield Frame(k / 10, rgb, others=views)


def test_one_file_per_camera_and_the_audio_are_written_and_handed_on(tmp_path):
    import av

    done = []
    media = SessionMedia(tmp_path, "s-1", video=True, audio=True, queue_size=1000,
                         on_done=lambda sid, files: done.append((sid, files)))  # fmt: skip
    for frame in _frames(20, others=2):
        media.frame(frame, np.zeros(N_FEATURES, np.float32))
        media.audio(frame.t, np.zeros(1600, np.float32))
    media.close()
    media.join()
    ((sid, files),) = done
    assert sid == "s-1"
    assert sorted(p.name for p in files) == ["audio.m4a", "camera-0.mp4", "camera-1.mp4",
                                              "camera-2.mp4"]  # fmt: skip
    with av.open(str(tmp_path / "camera-1.mp4")) as c:
        assert c.streams.video[0].codec_context.name == "h264"
        assert sum(1 for _ in c.decode(video=0)) == 20 and media.dropped == 0
    with av.open(str(tmp_path / "audio.m4a")) as c:
        assert c.streams.audio[0].codec_context.name == "aac"
    assert not list(tmp_path.glob("*.part"))


def test_a_writer_that_cannot_keep_up_drops_recorded_frames_and_counts_them(tmp_path):
    media = SessionMedia(tmp_path, "s-1", video=True, audio=False, queue_size=2)
    for frame in _frames(40, others=0):
        media.frame(frame, None)  # never blocks: the loop's frame goes on
    media.close()
    media.join()
    with __import__("av").open(str(tmp_path / "camera-0.mp4")) as c:
        written = sum(1 for _ in c.decode(video=0))
    assert media.dropped > 0 and written + media.dropped == 40


def _audio_seconds(path) -> float:
    import av

    with av.open(str(path)) as c:
        return sum(f.samples for f in c.decode(audio=0)) / 16_000


def _slow_writer(monkeypatch, seconds=0.01):
    """Each video frame takes the writer ``seconds`` more: a writer behind the loop."""
    from sayhi.runtime import _media

    encode = _media._Track.video

    def slow(self, t, rgb):
        time.sleep(seconds)
        encode(self, t, rgb)

    monkeypatch.setattr(_media._Track, "video", slow)


def test_under_back_pressure_video_frames_are_dropped_and_every_audio_sample_kept(
    tmp_path, monkeypatch
):
    _slow_writer(monkeypatch)
    media = SessionMedia(tmp_path, "s-1", video=True, audio=True, queue_size=4)
    chunk = 512  # 32 ms at 16 kHz, as the microphone gives them
    fed = 0
    for frame in _frames(60, others=2):  # 6 s of three cameras, fed at once
        media.frame(frame, None)
        while fed < (frame.t + 0.1) * 16_000:
            media.audio(fed / 16_000, np.full(chunk, 0.1, np.float32))
            fed += chunk
    media.close()
    media.join(60)
    assert media.dropped > 0  # the writer was behind: video frames were dropped ...
    kept = sum(media.summary()["frames"].values()) if hasattr(media, "summary") else None
    assert kept is None or kept + media.dropped == 180
    # ... and not one audio sample: the written audio is as long as the fed, to one AAC frame
    assert abs(_audio_seconds(tmp_path / "audio.m4a") - fed / 16_000) <= 1024 / 16_000


def test_the_audio_is_on_the_sessions_timeline_from_its_start_to_its_end(tmp_path):
    media = SessionMedia(tmp_path, "s-1", video=False, audio=True, t0=10.0)
    for k in range(int(16 * 16_000 / 512)):  # loop times 0 .. 16 s; the session is 10 .. 13 s
        media.audio(k * 512 / 16_000, np.full(512, 0.1, np.float32))
    media.close(13.0)
    media.join()
    assert abs(_audio_seconds(tmp_path / "audio.m4a") - 3.0) <= 1024 / 16_000


def test_a_gap_in_the_audio_is_filled_with_silence_so_it_stays_in_step(tmp_path):
    media = SessionMedia(tmp_path, "s-1", video=False, audio=True)
    for t in (0.0, 0.032, 1.0, 1.032):  # nothing came between 0.064 and 1.0 s
        media.audio(t, np.full(512, 0.1, np.float32))
    media.close(1.064)
    media.join()
    assert abs(_audio_seconds(tmp_path / "audio.m4a") - 1.064) <= 1024 / 16_000


def test_video_off_writes_no_file(tmp_path):  # features only: the default
    done = []
    media = SessionMedia(tmp_path, "s-1", video=False, audio=False,
                         on_done=lambda sid, files: done.append(files))  # fmt: skip
    for frame in _frames(5):
        media.frame(frame, None)
    media.close()
    media.join()
    assert done == [[]] and not list(tmp_path.iterdir())


def test_faces_on_another_camera_are_blurred(tmp_path):
    import cv2

    from sayhi.runtime._media import haar_blur

    photo = cv2.imread("/usr/share/doc/opencv-doc/examples/data/messi5.jpg")
    if photo is None:
        pytest.skip("opencv-doc's sample photos are not installed (.ci/run installs them)")
    rgb = cv2.cvtColor(photo, cv2.COLOR_BGR2RGB)
    out = haar_blur()(rgb)
    face = (slice(100, 125), slice(232, 258))  # Messi's face (the cascade finds it there)
    assert np.abs(out[face].astype(int) - rgb[face]).mean() > 2.0
    assert np.array_equal(out[250:, :100], rgb[250:, :100])  # the lawn: untouched


def _run(args):
    return subprocess.run([sys.executable, "-m", "sayhi.cli", "run", *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.slow  # a sayhi run of its own, over 20 s
def test_a_lab_records_each_camera_of_a_consented_session(tiny_model, tmp_path):
    log = tmp_path / "log"
    proc = _run(["--model", str(tiny_model), "--video", str(CARPHONE), "--video", str(CARPHONE),
                 "--greeting", "Hallo!", "--log", str(log), "--record-video", "--blur-faces"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    assert sorted(p.name for p in folder.glob("*.mp4")) == ["camera-0.mp4", "camera-1.mp4"]
    meta = json.loads((folder / "meta.json").read_text())
    assert meta["record_video"] is True


@pytest.mark.slow  # a sayhi run of its own, over 20 s
def test_a_lab_recording_with_a_microphone_has_audio_as_long_as_its_video(tiny_model, tmp_path):
    import av
    from audio_helpers import mux_with_video

    noise = np.random.default_rng(0).normal(0, 0.05, 16_000 * 4).astype(np.float32)
    clip = mux_with_video(CARPHONE, noise, tmp_path / "clip.mp4")  # the carphone man, 4 s
    log = tmp_path / "log"
    proc = _run(["--model", str(tiny_model), "--video", str(clip), "--video", str(CARPHONE),
                 "--audio", str(clip), "--greeting", "Hallo!", "--log", str(log),
                 "--record-video"])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    with av.open(str(folder / "camera-0.mp4")) as c:
        video_s = sum(1 for _ in c.decode(video=0)) / 10
    assert video_s > 2.0
    assert abs(_audio_seconds(folder / "audio.m4a") - video_s) <= 0.15  # to about a frame
    lines = [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]
    assert [x["type"] for x in lines[-2:]] == ["recording", "session_end"]
    said = lines[-2]["data"]
    assert said["frames"]["camera-0.mp4"] == round(video_s * 10) and said["dropped"] == 0


@pytest.mark.slow  # a sayhi run of its own, over 20 s
def test_features_only_is_the_default(tiny_model, tmp_path):  # the control
    log = tmp_path / "log"
    proc = _run(["--model", str(tiny_model), "--video", str(CARPHONE), "--video", str(CARPHONE),
                 "--greeting", "Hallo!", "--log", str(log)])  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    assert not list(folder.glob("*.mp4")) and not list(folder.glob("*.m4a"))


# ------------------------------------------------------- against the real back-end


@pytest.fixture(scope="module")
def serve(tmp_path_factory):
    from runtime_helpers import Serve

    server = Serve(tmp_path_factory.mktemp("serve")).start()
    yield server
    server.stop()


def _small_mp4(path):
    import av

    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=10)
        stream.width, stream.height, stream.pix_fmt = 64, 48, "yuv420p"
        for _ in range(5):
            out.mux(stream.encode(av.VideoFrame.from_ndarray(np.zeros((48, 64, 3), np.uint8),
                                                             format="rgb24")))  # fmt: skip
        out.mux(stream.encode(None))
    return path


def test_the_real_back_end_switches_recording_and_takes_or_refuses_the_media(serve, tmp_path):
    from runtime_helpers import ADMIN_KEY, ROBOT_KEY

    from sayhi.runtime._machine import BackendCall

    station = "media-1"
    admin = serve.client(ADMIN_KEY)
    notes: list[str] = []
    backend = HttpBackend(serve.url, ROBOT_KEY, station, tmp_path, notice=notes.append)
    try:
        off = backend._do(BackendCall("start_session", {"give_consent": True}))
        assert off.ok and off.data["recording"] == {"video": False, "audio": False}
        r = admin.put("/admin/recording", json={"station_id": station, "video": True,
                                                "audio": False})  # fmt: skip
        assert r.status_code == 200, r.text
        on = backend._do(BackendCall("start_session", {"give_consent": True}))
        assert on.data["recording"] == {"video": True, "audio": False}
        sid_on, sid_off = on.data["session_id"], off.data["session_id"]
        for sid in (sid_on, sid_off):
            (tmp_path / sid).mkdir()
            _small_mp4(tmp_path / sid / "camera-0.mp4")
        (tmp_path / sid_on / "audio.m4a").write_bytes(b"\x00" * 64)
        backend.upload(
            sid_on, [tmp_path / sid_on / "camera-0.mp4", tmp_path / sid_on / "audio.m4a"]
        )
        backend.upload(sid_off, [tmp_path / sid_off / "camera-0.mp4"])
        assert _wait_until(lambda: not list(tmp_path.glob("*/*.mp4")) and
                           not list(tmp_path.glob("*/*.m4a")))  # fmt: skip
        assert backend.uploaded == 1  # the video of the session started with video on
        refused = [n for n in notes if "refused" in n]
        assert len(refused) == 2  # its audio (off), the other session's video (started off)
    finally:
        backend.close(timeout_s=0)
