"""A consented session's media: one video per camera and the audio, written off the loop.

Only for a session that has consent, and only when recording is on for it
(the back-end's switch for the station, asked at the session's start; a
lab without a back-end: ``--record-video``). Files, in the session's folder::

    camera-0.mp4  the decision camera (H.264), camera-1.mp4 ... the others
    audio.m4a     the microphone (AAC, 16 kHz mono), with --audio

Both on the session's timeline: time 0 is the session's start on the loop's
clock (``t0``), a video frame is placed at its time on the 10 fps grid and
an audio chunk at its time to the sample, so the files play in step.

The loop hands frames over by reference (no copy); a writer thread of its
own, at a lower CPU priority than the loop (``nice`` +10 for that thread, on
Linux), blurs the faces (``--blur-faces``: the decision camera by its face
landmarks, the others by OpenCV's shipped Haar face detector), encodes
(PyAV: x264 ``ultrafast``, one thread per file; AAC) and writes. **Audio is
never dropped**: its chunks (64 KB a second) wait in a queue without bound
and the writer takes them first. If the writer cannot keep up, recorded
*video* frames are dropped past ``queue_size`` waiting frames and counted
(:meth:`SessionMedia.summary`: the ``recording`` record of the session
log), never the loop's decision frames. A file is written under a
temporary name and renamed when complete; ``on_done(session_id, files)``
is called from the writer thread at the end (the back-end's upload).
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np

from sayhi.schema import FPS

__all__ = ["CONTENT_TYPES", "SessionMedia", "haar_blur"]

CONTENT_TYPES = {".mp4": "video/mp4", ".m4a": "audio/mp4", ".wav": "audio/wav",
                 ".mkv": "video/x-matroska"}  # fmt: skip
AUDIO_FILE = "audio.m4a"
_RATE = 16_000
#: x264's settings: ``ultrafast`` takes about 3 ms of one core per 640x480 frame (the
#: default preset about 22 ms), one thread per file (no pool of threads per camera).
X264_OPTIONS = {"preset": "ultrafast", "threads": "1"}
#: Seconds the writer waits after the session's end for audio still on its way.
AUDIO_GRACE_S = 1.0
#: The writer thread's ``nice`` increment (the loop's thread keeps its priority).
WRITER_NICE = 10


def camera_file(k: int) -> str:
    return f"camera-{k}.mp4"


class _Track:
    """One PyAV output file (video or audio), opened on its first data, renamed when done.

    Times are seconds on the session's timeline (0: its start).
    """

    def __init__(self, path: Path, kind: str):
        self.path, self.kind = path, kind
        self.part = path.with_name(path.name + ".part")
        self._out = self._stream = None
        self._pts = -1  # video: the last frame's pts (10 fps grid)
        self.samples = 0  # audio: samples placed on the timeline (written or pending)
        self.gap_samples = 0  # audio: silence put where no chunk came
        self._pending: list[np.ndarray] = []
        self._n_pending = 0

    def _open(self, rgb: np.ndarray | None) -> None:
        import av

        self._out = av.open(str(self.part), "w", format="mp4" if self.kind == "video" else "ipod")
        if self.kind == "video":
            h, w = rgb.shape[:2]
            self._stream = self._out.add_stream("libx264", rate=int(FPS), options=X264_OPTIONS)
            self._stream.width, self._stream.height = w - w % 2, h - h % 2
            self._stream.pix_fmt = "yuv420p"
            self._stream.codec_context.time_base = Fraction(1, int(FPS))
        else:
            self._stream = self._out.add_stream("aac", rate=_RATE, layout="mono")
            self._pts = 0

    def video(self, t: float, rgb: np.ndarray) -> None:
        import av

        if self._out is None:
            self._open(rgb)
        pts = max(int(round(t * FPS)), self._pts + 1)  # strictly increasing, on the 10 fps grid
        self._pts = pts
        h, w = self._stream.height, self._stream.width
        frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(rgb[:h, :w]), format="rgb24")
        frame.pts = pts
        self._out.mux(self._stream.encode(frame.reformat(format="yuv420p")))

    def audio(self, t: float, chunk: np.ndarray, t_end: float | None = None) -> None:
        """``chunk`` (16 kHz mono) starting at ``t``: placed at its sample on the timeline.

        Samples before 0, before what is placed already (a repeat) or after
        ``t_end`` are left out; a gap before ``t`` is filled with silence.
        """
        start = int(round(t * _RATE))
        stop = start + len(chunk)
        if t_end is not None:
            stop = min(stop, int(round(t_end * _RATE)))
        lo = max(start, self.samples)
        if stop <= lo:
            return
        if self._out is None:
            self._open(None)
        if lo > self.samples:
            self.gap_samples += lo - self.samples
            self._add(np.zeros(lo - self.samples, dtype=np.float32))
        self._add(np.asarray(chunk[lo - start : stop - start], dtype=np.float32))

    def _add(self, block: np.ndarray) -> None:
        self._pending.append(block)
        self._n_pending += len(block)
        self.samples += len(block)
        size = self._stream.codec_context.frame_size or 1024
        if self._n_pending >= size:
            data = np.concatenate(self._pending)
            n = len(data) - len(data) % size
            for k in range(0, n, size):
                self._encode_audio(data[k : k + size])
            self._pending, self._n_pending = [data[n:]], len(data) - n

    def _encode_audio(self, block: np.ndarray) -> None:
        import av

        frame = av.AudioFrame.from_ndarray(block.reshape(1, -1), format="fltp", layout="mono")
        frame.sample_rate = _RATE
        frame.pts = self._pts
        self._pts += len(block)
        self._out.mux(self._stream.encode(frame))

    def finish(self) -> Path | None:
        if self._out is None:
            return None
        if self.kind == "audio" and self._n_pending:  # the last, short frame
            self._encode_audio(np.concatenate(self._pending))
        self._out.mux(self._stream.encode(None))
        self._out.close()
        self.part.replace(self.path)
        return self.path

    def abort(self) -> None:
        if self._out is not None:
            try:
                self._out.close()
            except Exception:  # the partial file is removed either way
                pass
        self.part.unlink(missing_ok=True)


class SessionMedia:
    """One session's recording (see the module docstring).

    Parameters
    ----------
    folder : Path
        The session's folder.
    session_id : str
    video, audio : bool
        What the back-end (or the lab's ``--record-video``) allows.
    t0 : float
        The session's start on the loop's clock (time 0 of the files).
    blur : bool
        Blur faces on every camera.
    on_done : callable
        ``on_done(session_id, [paths])`` from the writer thread when the files are complete.
    queue_size : int
        Video frames waiting for the writer; more are dropped and counted
        (``dropped``). Audio is never dropped.
    """

    def __init__(self, folder: Path, session_id: str, *, video: bool, audio: bool,
                 t0: float = 0.0, blur: bool = False,
                 on_done: Callable = lambda sid, files: None,
                 notice: Callable[[str], None] = print, queue_size: int = 64):  # fmt: skip
        self.folder, self.session_id = Path(folder), session_id
        self.video_on, self.audio_on, self.blur = video, audio, blur
        self.t0, self.queue_size = float(t0), queue_size
        self.on_done, self.notice = on_done, notice
        self.dropped = 0
        self.kept: dict[str, int] = {}  # per camera file: video frames handed to the writer
        self._cond = threading.Condition()
        self._video: deque = deque()
        self._audio: deque = deque()  # no bound: audio is never dropped
        self._t_end: float | None = None  # set by close(), on the session's timeline
        self._horizon = 0.0  # the loop's time on the timeline: audio after it waits
        self._closed_at: float | None = None
        self._sealed = False  # takes no more audio
        self._tracks: dict[str, _Track] = {}
        self._blur_other = None
        self._thread = threading.Thread(target=self._run, name=f"media-{session_id[:8]}",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    # ------------------------------------------------------- the loop's side
    def frame(self, frame, row: np.ndarray | None) -> None:
        """The decision frame (with its feature row, for the blur) and the other cameras'.

        Also the loop's time: audio read ahead of it (a file in step) waits for it.
        """
        if frame is None:
            return
        with self._cond:
            self._horizon = max(self._horizon, frame.t - self.t0 + 1 / FPS)
            self._cond.notify()
        if not self.video_on or frame.rgb is None:
            return
        items = [(camera_file(0), frame.t - self.t0, frame.rgb, row)]
        items += [
            (camera_file(k), v.t - self.t0, v.rgb, None) for k, v in enumerate(frame.others, 1)
        ]
        with self._cond:
            for item in items:
                if len(self._video) >= self.queue_size:
                    self.dropped += 1  # the writer is behind: a recorded frame, not the loop's
                    continue
                self._video.append(item)
                self.kept[item[0]] = self.kept.get(item[0], 0) + 1
            self._cond.notify()

    def audio(self, t: float, chunk: np.ndarray) -> None:
        """A microphone chunk starting at loop time ``t`` (any thread); never dropped."""
        if not self.audio_on or self._sealed:
            return
        with self._cond:
            self._audio.append((t - self.t0, chunk))
            self._cond.notify()

    def wants_audio(self) -> bool:
        return self.audio_on and not self._sealed

    def summary(self) -> dict:
        """What the session log's ``recording`` record says: frames kept and dropped per camera."""
        return {"video": self.video_on, "audio": self.audio_on,
                "frames": dict(self.kept), "dropped": self.dropped}  # fmt: skip

    def close(self, t_end: float | None = None) -> None:
        """End of the session at loop time ``t_end``: the writer finishes the files (never
        waited for here); audio up to ``t_end`` still on its way is taken for a moment."""
        with self._cond:
            self._t_end = None if t_end is None else t_end - self.t0
            self._closed_at = time.monotonic()
            self._cond.notify()

    def join(self, timeout_s: float = 10.0) -> None:
        self._thread.join(timeout_s)

    @property
    def finishing(self) -> bool:
        return self._thread.is_alive()

    # ------------------------------------------------------------ the thread
    def _audio_short(self) -> bool:
        """Closed, but the audio does not reach the session's end yet (within the grace)."""
        if not self.audio_on or self._t_end is None:
            return False
        track = self._tracks.get(AUDIO_FILE)
        placed = 0.0 if track is None else track.samples / _RATE
        return placed < self._t_end - 1 / _RATE and \
            time.monotonic() < self._closed_at + AUDIO_GRACE_S  # fmt: skip

    def _next(self):
        """The next item (audio up to the loop's time first), or None once closed and done."""
        with self._cond:
            while True:
                horizon = self._horizon if self._t_end is None else self._t_end
                if self._audio and (self._audio[0][0] < horizon or self._sealed):
                    return ("audio", *self._audio.popleft())
                if self._video:
                    return ("video", *self._video.popleft())
                if self._closed_at is not None and not self._audio_short():
                    self._sealed = True  # what is left is after the end: left out
                    if not self._audio:
                        return None
                    continue
                self._cond.wait(0.05 if self._closed_at is not None else None)

    def _run(self) -> None:
        _lower_priority()
        failed = None
        while (item := self._next()) is not None:
            if failed is None:
                try:
                    self._write(item)
                except Exception as exc:  # noted below; the queues are still emptied
                    failed = exc
        try:
            files = [] if failed else [p for p in (t.finish() for t in self._tracks.values())
                                       if p is not None]  # fmt: skip
        except Exception as exc:
            failed = exc
        if failed is not None:  # a recording that fails leaves no partial file behind
            for track in self._tracks.values():
                track.abort()
            self.notice(f"session {self.session_id}: recording failed ({failed}); no media kept")
            return
        if self.dropped:
            self.notice(f"session {self.session_id}: {self.dropped} recorded video frame(s) "
                        "dropped (the writer was behind; no audio dropped)")  # fmt: skip
        self.on_done(self.session_id, files)

    def _track(self, name: str, kind: str) -> _Track:
        track = self._tracks.get(name)
        if track is None:
            track = self._tracks[name] = _Track(self.folder / name, kind)
        return track

    def _write(self, item: tuple) -> None:
        if item[0] == "audio":
            _, t, chunk = item
            self._track(AUDIO_FILE, "audio").audio(t, chunk, self._t_end)
            return
        _, name, t, data, row = item
        if self.blur:
            from sayhi.runtime.recording import blur_faces

            if row is None and self._blur_other is None:
                self._blur_other = haar_blur()  # loaded here: not on the loop's thread
            data = blur_faces(data, row) if row is not None else self._blur_other(data)
        self._track(name, "video").video(t, data)


def _lower_priority() -> None:
    """The calling thread (only) at ``nice`` +WRITER_NICE: the loop's frame goes first."""
    try:
        os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), WRITER_NICE)
    except (AttributeError, OSError):  # not Linux, or not allowed: the same priority
        pass


def haar_blur(max_width: int = 640):
    """``rgb -> rgb`` with the faces OpenCV's shipped frontal Haar cascade finds blurred
    (on the frame scaled down to ``max_width``: cheap, for the cameras that do not decide)."""
    import cv2

    cascade = cv2.CascadeClassifier(cv2.data.haarcascades + "haarcascade_frontalface_default.xml")

    def blur(rgb: np.ndarray) -> np.ndarray:
        scale = min(1.0, max_width / rgb.shape[1])
        small = cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), None, fx=scale, fy=scale)
        out = rgb.copy()
        for x, y, w, h in cascade.detectMultiScale(small, 1.1, 4):
            x0, y0 = int(x / scale * 0.9), int(y / scale * 0.9)
            x1, y1 = int((x + w) / scale * 1.1), int((y + h) / scale * 1.1)
            roi = out[y0:y1, x0:x1]
            if roi.size:
                k = max(3, (min(roi.shape[:2]) // 2) | 1)
                out[y0:y1, x0:x1] = cv2.GaussianBlur(roi, (k, k), 0)
        return out

    return blur
