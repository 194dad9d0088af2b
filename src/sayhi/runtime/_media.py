"""A consented session's media: one video per camera and the audio, written off the loop.

Only for a session that has consent, and only when recording is on for it
(the back-end's switch for the station, asked at the session's start; a
lab without a back-end: ``--record-video``). Files, in the session's folder::

    camera-0.mp4  the decision camera (H.264), camera-1.mp4 ... the others
    audio.m4a     the microphone (AAC, 16 kHz mono), with --audio

Frames and audio chunks go into a bounded queue; a writer thread blurs the
faces (``--blur-faces``: the decision camera by its face landmarks, the
others by OpenCV's shipped Haar face detector), encodes (PyAV) and writes.
If the writer cannot keep up, recorded frames are dropped and counted
(``dropped``), never the loop's decision frames. A file is written under a
temporary name and renamed when complete; ``on_done(session_id, files)``
is called from the writer thread at the end (the back-end's upload).
"""

from __future__ import annotations

import queue
import threading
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


def camera_file(k: int) -> str:
    return f"camera-{k}.mp4"


class _Track:
    """One PyAV output file (video or audio), opened on its first data, renamed when done."""

    def __init__(self, path: Path, kind: str):
        self.path, self.kind = path, kind
        self.part = path.with_name(path.name + ".part")
        self._out = self._stream = None
        self._pts = -1
        self._pending = np.zeros(0, dtype=np.float32)

    def _open(self, rgb: np.ndarray | None) -> None:
        import av

        self._out = av.open(str(self.part), "w", format="mp4" if self.kind == "video" else "ipod")
        if self.kind == "video":
            h, w = rgb.shape[:2]
            self._stream = self._out.add_stream("libx264", rate=int(FPS))
            self._stream.width, self._stream.height = w - w % 2, h - h % 2
            self._stream.pix_fmt = "yuv420p"
            self._stream.codec_context.time_base = Fraction(1, int(FPS))
        else:
            self._stream = self._out.add_stream("aac", rate=_RATE, layout="mono")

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

    def audio(self, chunk: np.ndarray) -> None:
        if self._out is None:
            self._open(None)
        self._pending = np.concatenate([self._pending, chunk.astype(np.float32)])
        size = self._stream.codec_context.frame_size or 1024
        while len(self._pending) >= size:
            self._encode_audio(self._pending[:size])
            self._pending = self._pending[size:]

    def _encode_audio(self, block: np.ndarray) -> None:
        import av

        frame = av.AudioFrame.from_ndarray(block.reshape(1, -1), format="fltp", layout="mono")
        frame.sample_rate = _RATE
        self._pts = 0 if self._pts < 0 else self._pts
        frame.pts = self._pts
        self._pts += len(block)
        self._out.mux(self._stream.encode(frame))

    def finish(self) -> Path | None:
        if self._out is None:
            return None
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
    blur : bool
        Blur faces on every camera.
    on_done : callable
        ``on_done(session_id, [paths])`` from the writer thread when the files are complete.
    queue_size : int
        Frames/chunks waiting for the writer; more are dropped (``dropped``).
    """

    def __init__(self, folder: Path, session_id: str, *, video: bool, audio: bool,
                 blur: bool = False, on_done: Callable = lambda sid, files: None,
                 notice: Callable[[str], None] = print, queue_size: int = 64):  # fmt: skip
        self.folder, self.session_id = Path(folder), session_id
        self.video_on, self.audio_on, self.blur = video, audio, blur
        self.on_done, self.notice = on_done, notice
        self.dropped = 0
        self._closed = False
        self._tracks: dict[str, _Track] = {}
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._blur_other = haar_blur() if blur and video else None
        self._thread = threading.Thread(target=self._run, name=f"media-{session_id[:8]}",
                                        daemon=True)  # fmt: skip
        self._thread.start()

    # ------------------------------------------------------- the loop's side
    def frame(self, frame, row: np.ndarray | None) -> None:
        """The decision frame (with its feature row, for the blur) and the other cameras'."""
        if not self.video_on or frame is None or frame.rgb is None:
            return
        self._put(("video", 0, frame.t, frame.rgb, row))
        for k, view in enumerate(frame.others, 1):
            self._put(("video", k, frame.t, view.rgb, None))

    def audio(self, t: float, chunk: np.ndarray) -> None:
        """A microphone chunk (from the audio reader's thread)."""
        if self.audio_on:
            self._put(("audio", 0, t, chunk, None))

    def _put(self, item) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1  # the writer is behind: a recorded frame is lost, not the loop's

    def close(self) -> None:
        """End of the session: the writer finishes the files (never waited for here)."""
        self._closed = True
        try:
            self._queue.put_nowait(None)
        except queue.Full:
            pass  # the writer sees _closed once it has emptied the queue

    def join(self, timeout_s: float = 10.0) -> None:
        self._thread.join(timeout_s)

    @property
    def finishing(self) -> bool:
        return self._thread.is_alive()

    # ------------------------------------------------------------ the thread
    def _items(self):
        while True:
            try:
                item = self._queue.get(timeout=0.2)
            except queue.Empty:
                if self._closed:
                    return
                continue
            if item is None:
                return
            yield item

    def _run(self) -> None:
        failed = None
        for item in self._items():
            if failed is None:
                try:
                    self._write(*item)
                except Exception as exc:  # noted below; the queue is still emptied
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
            self.notice(f"session {self.session_id}: {self.dropped} recorded frame(s) dropped "
                        "(the writer was behind)")  # fmt: skip
        self.on_done(self.session_id, files)

    def _write(self, kind: str, k: int, t: float, data: np.ndarray, row) -> None:
        name = camera_file(k) if kind == "video" else AUDIO_FILE
        track = self._tracks.get(name) or self._tracks.setdefault(
            name, _Track(self.folder / name, kind)
        )
        if kind == "audio":
            track.audio(data)
            return
        if self.blur:
            from sayhi.runtime.recording import blur_faces

            data = blur_faces(data, row) if row is not None else self._blur_other(data)
        track.video(t, data)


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
