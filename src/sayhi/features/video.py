"""Reading videos, stills and cameras, and writing videos: the I/O edge of features.

Everything that opens a file or a device for ``sayhi.features`` is here (model
files are in :mod:`sayhi.features.model_files`). Frames leave this module as
RGB ``uint8`` arrays with a timestamp in seconds, the only thing the extractor
takes, so a recorded video and a live camera look the same to it.

Decoding is OpenCV's (FFmpeg backend). Every failure is translated into a
:class:`~sayhi.errors.VideoError` that names the file and says what is wrong.
"""

from __future__ import annotations

import os
import struct
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sayhi._atomic import staged_file
from sayhi.errors import VideoError

__all__ = [
    "VIDEO_SUFFIXES",
    "VideoInfo",
    "probe_video",
    "VideoReader",
    "read_image",
    "CameraReader",
    "VideoWriter",
    "find_videos",
    "open_recording",
    "variable_rate",
    "frames_look_gray",
]

#: File endings taken from a folder (a file named explicitly is always tried).
VIDEO_SUFFIXES = (".mp4", ".m4v", ".mov", ".avi", ".mkv", ".webm", ".mpg", ".mpeg", ".wmv")

#: Still images: FFmpeg opens them as one-frame videos, which is never what is meant.
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".gif")

#: Frames smaller than this on either side are refused: MediaPipe finds nobody
#: in them and a "valid" all-zero table would hide the problem.
MIN_SIDE_PX = 32
#: An AVI's headers (hdrl) come first; its stream header lies in this many bytes.
_AVI_HEAD_BYTES = 16384


@dataclass(frozen=True)
class VideoInfo:
    """What a video file says about itself (the frame count is the container's estimate)."""

    path: Path
    width: int
    height: int
    fps: float
    n_frames: int
    header_fps: float | None = None

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps if self.fps > 0 else float("nan")

    @property
    def rate_note(self) -> str:
        """One line when the container's header gives no frame rate (else empty)."""
        if self.header_fps != 0.0:
            return ""
        used = f"timed at {self.fps:g} fps, FFmpeg's guess" if self.fps > 0 else "no rate"
        return f"the AVI header says 0 fps; {used} (if wrong, re-mux it with its real rate)"


def avi_header_fps(head: bytes) -> float | None:
    """The frame rate the first video stream header (``strh``) of an AVI gives.

    ``head`` is the file's first bytes (the headers come first). Returns
    dwRate / dwScale, 0.0 where either is 0, None when ``head`` is not an
    AVI or holds no video stream header.
    """
    if head[:4] != b"RIFF" or head[8:12] != b"AVI ":
        return None
    at = head.find(b"strh")
    while at >= 0 and head[at + 8 : at + 12] != b"vids":
        at = head.find(b"strh", at + 4)
    if at < 0 or len(head) < at + 36:
        return None
    # strh, size; then type, handler, flags, priority+language, initial frames, scale, rate
    scale, rate = struct.unpack_from("<II", head, at + 28)
    return rate / scale if scale and rate else 0.0


def _cv2():
    # OpenCV and its FFmpeg print warnings for every damaged file straight to
    # stderr; the VideoError raised here says it better, once. The variables
    # only count before cv2's first import, so set them before it.
    os.environ.setdefault("OPENCV_LOG_LEVEL", "ERROR")
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    import cv2

    return cv2


def _check_file(path: Path) -> None:
    if not path.exists():
        raise VideoError(f"video '{path}' does not exist")
    if path.is_dir():
        raise VideoError(f"'{path}' is a folder, not a video")
    if path.stat().st_size == 0:
        raise VideoError(f"video '{path}' is empty (0 bytes)")
    if path.suffix.lower() in IMAGE_SUFFIXES:
        raise VideoError(
            f"'{path}' is a still image, not a video (stills: sayhi.features.extract_image)"
        )


def _open(path: Path):
    cv2 = _cv2()
    cap = cv2.VideoCapture(str(path), cv2.CAP_FFMPEG)
    if not cap.isOpened():
        cap.release()
        raise VideoError(
            f"video '{path}' could not be opened: not a video FFmpeg can decode "
            "(unsupported format, or a damaged/truncated file)"
        )
    return cap


def probe_video(path: str | os.PathLike, *, min_side_px: int = MIN_SIDE_PX) -> VideoInfo:
    """Open a video, decode its first frame, and return its properties.

    Raises
    ------
    VideoError
        If the file is missing, empty, not a decodable video, has no frames,
        or is smaller than ``min_side_px`` on a side.
    """
    path = Path(path)
    _check_file(path)
    cv2 = _cv2()
    cap = _open(path)
    try:
        ok, frame = cap.read()
        if not ok or frame is None:
            raise VideoError(f"video '{path}' has no decodable frame (truncated or not a video?)")
        h, w = frame.shape[:2]
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    finally:
        cap.release()
    if min(w, h) < min_side_px:
        raise VideoError(
            f"video '{path}' is too small ({w}x{h}); frames must be at least "
            f"{min_side_px} px on each side"
        )
    header = None
    if path.suffix.lower() == ".avi":
        with open(path, "rb") as fh:
            header = avi_header_fps(fh.read(_AVI_HEAD_BYTES))
    fps = fps if np.isfinite(fps) else 0.0
    return VideoInfo(path, int(w), int(h), fps, max(n, 0), header)


class VideoReader:
    """Frames of a video file in order, as ``(index, timestamp_s, rgb)``.

    Timestamps are the container's presentation times (so a variable frame
    rate is kept); where the backend gives none, ``index / fps``.

    Parameters
    ----------
    path : path-like
    min_side_px : int
        See :func:`probe_video`.

    Raises
    ------
    VideoError
        When opening (see :func:`probe_video`), and while reading if decoding
        stops well before the container's frame count (a truncated file).

    Examples
    --------
    >>> with VideoReader("clip.mp4") as video:          # doctest: +SKIP
    ...     for index, t, rgb in video:
    ...         ...
    """

    def __init__(self, path: str | os.PathLike, *, min_side_px: int = MIN_SIDE_PX):
        self.path = Path(path)
        self.info = probe_video(self.path, min_side_px=min_side_px)
        self._cap = _open(self.path)
        self.n_read = 0
        self.grayscale = True
        self.intervals: list[float] = []

    def __enter__(self) -> VideoReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        cv2 = _cv2()
        cap = self._cap
        if cap is None:
            raise VideoError(f"video '{self.path}' is closed")
        fps = self.info.fps
        last = None
        while True:
            ok, bgr = cap.read()
            if not ok or bgr is None:
                break
            pos_ms = cap.get(cv2.CAP_PROP_POS_MSEC)
            index = self.n_read
            if (
                pos_ms is not None
                and np.isfinite(pos_ms)
                and (last is None or pos_ms / 1000 > last)
            ):
                t = pos_ms / 1000.0
            elif fps > 0:
                t = index / fps
            else:
                raise VideoError(f"video '{self.path}' has neither timestamps nor a frame rate")
            if last is not None and t <= last:
                # a backend that repeats a time: keep the clock moving at the nominal rate
                t = last + (1.0 / fps if fps > 0 else 1e-3)
            if last is not None:
                self.intervals.append(t - last)
            last = t
            if self.grayscale and index % 10 == 0:
                self.grayscale = frames_look_gray(bgr)
            self.n_read += 1
            yield index, t, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        expected = self.info.n_frames
        if expected > 0 and self.n_read < 0.9 * expected and expected - self.n_read > 2:
            raise VideoError(
                f"video '{self.path}' could not be decoded after frame {self.n_read} of "
                f"{expected} (truncated file?)"
            )

    @property
    def variable_rate(self) -> bool:
        """True when frame intervals vary by more than half the median interval."""
        return variable_rate(self.intervals)


def variable_rate(intervals) -> bool:
    """True when intervals between frames vary by more than half their median."""
    if len(intervals) < 3:
        return False
    d = np.asarray(intervals)
    med = float(np.median(d))
    return bool(med > 0 and (d.max() - d.min()) > 0.5 * med)


def frames_look_gray(image: np.ndarray) -> bool:
    """True when a colour frame (RGB or BGR) holds a grayscale picture."""
    # A grayscale source decoded through YUV 4:2:0 comes back with channels a
    # few levels apart, never identical; colour footage differs by far more.
    b, g, r = (image[..., i].astype(np.int16) for i in range(3))
    return bool(max(np.abs(b - g).max(), np.abs(g - r).max()) <= 12)


def open_recording(
    path: str | os.PathLike, *, topic: str | None = None, min_side_px: int = MIN_SIDE_PX
):
    """A :class:`VideoReader` for a video, a :class:`~sayhi.features._rosbag.BagReader` for a rosbag.

    Both yield ``(index, timestamp_s, rgb)`` and carry ``info``, ``n_read``,
    ``grayscale`` and ``variable_rate``; ``topic`` is the bag's camera topic.
    """
    from sayhi.features._rosbag import BagReader, is_bag

    if is_bag(path):
        return BagReader(path, topic=topic, min_side_px=min_side_px)
    return VideoReader(path, min_side_px=min_side_px)


def read_image(path: str | os.PathLike) -> np.ndarray:
    """A still image as (H, W, 3) uint8 RGB.

    Raises
    ------
    VideoError
        If the file is missing, empty or not an image OpenCV can decode.
    """
    path = Path(path)
    if not path.is_file():
        raise VideoError(f"image '{path}' does not exist")
    if path.stat().st_size == 0:
        raise VideoError(f"image '{path}' is empty (0 bytes)")
    cv2 = _cv2()
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise VideoError(f"image '{path}' could not be decoded (not an image, or damaged)")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


class CameraReader:
    """A camera (or stream URL) captured on its own thread; :meth:`read` gives the newest frame.

    Capture runs on a background thread so a slow consumer never lets the
    driver's buffer fill up with stale frames: the consumer always gets the
    latest frame, stamped with ``time.monotonic()`` when it was grabbed, and
    each frame at most once (timestamps strictly increase, as the extractor needs).

    Parameters
    ----------
    source : int or str
        Camera index (``0``) or anything ``cv2.VideoCapture`` opens.
    width, height : int, optional
        Requested capture size.

    Raises
    ------
    VideoError
        If the camera cannot be opened.
    """

    def __init__(
        self, source: int | str = 0, *, width: int | None = None, height: int | None = None
    ):
        cv2 = _cv2()
        self.source = source
        self._cap = cv2.VideoCapture(source)
        if not self._cap.isOpened():
            self._cap.release()
            raise VideoError(f"camera {source!r} could not be opened")
        if width:
            self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        if height:
            self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._cond = threading.Condition()
        self._frame: tuple[float, np.ndarray] | None = None
        self._served: float | None = None
        self._stopped = False
        self._thread = threading.Thread(target=self._run, name=f"camera-{source}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        cv2 = _cv2()
        while not self._stopped:
            ok, bgr = self._cap.read()
            t = time.monotonic()
            with self._cond:
                if not ok:
                    self._stopped = True
                else:
                    self._frame = (t, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
                self._cond.notify_all()

    def read(self, timeout_s: float = 1.0) -> tuple[float, np.ndarray]:
        """The newest frame not served before, as ``(timestamp_s, rgb)``.

        Raises
        ------
        VideoError
            If no new frame arrives within ``timeout_s`` or the camera stopped.
        """
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._frame is None or self._frame[0] == self._served:
                if self._stopped:
                    raise VideoError(f"camera {self.source!r} stopped delivering frames")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise VideoError(f"camera {self.source!r} gave no frame within {timeout_s} s")
                self._cond.wait(left)
            t, rgb = self._frame
            self._served = t
            return t, rgb

    def __iter__(self) -> Iterator[tuple[float, np.ndarray]]:
        while True:
            try:
                yield self.read()
            except VideoError:
                if self._stopped:
                    return
                raise

    def close(self) -> None:
        self._stopped = True
        self._thread.join(timeout=2.0)
        self._cap.release()

    def __enter__(self) -> CameraReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class VideoWriter:
    """Write RGB frames to an .mp4 atomically (:func:`sayhi._atomic.staged_file`).

    Frames go to a temporary file beside ``path``, renamed into place when the
    ``with`` block ends without an error and at least one frame was written;
    otherwise the temporary file is removed and ``path`` is left as it was.

    Raises
    ------
    VideoError
        If OpenCV cannot open an encoder for the file.
    """

    def __init__(self, path: str | os.PathLike, fps: float, size: tuple[int, int]):
        cv2 = _cv2()
        self.path = Path(path)
        self._stage = staged_file(self.path, suffix=self.path.suffix or ".mp4")
        tmp = self._stage.__enter__()
        self._writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), size)
        if not self._writer.isOpened():
            self._abandon()
            raise VideoError(f"could not open a video encoder for '{self.path}'")
        self.n_written = 0

    def _abandon(self) -> None:
        # staged_file removes its temporary file when the block fails
        error = VideoError(f"nothing written to '{self.path}'")
        self._stage.__exit__(VideoError, error, None)

    def write(self, rgb: np.ndarray) -> None:
        cv2 = _cv2()
        self._writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        self.n_written += 1

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._writer.release()
        if exc_type is None and self.n_written:
            self._stage.__exit__(None, None, None)
        elif exc_type is not None:
            self._stage.__exit__(exc_type, exc, tb)
        else:
            self._abandon()


def _recordings_in(folder: Path) -> list[Path]:
    """Videos and rosbags under a folder; a ROS 2 bag folder is one recording, not searched."""
    from sayhi.features._rosbag import is_bag

    if is_bag(folder):
        return [folder]
    found = []
    for p in sorted(folder.iterdir()):
        if p.is_dir() and not p.is_symlink():
            found.extend(_recordings_in(p))
        elif p.suffix.lower() in VIDEO_SUFFIXES or is_bag(p):
            found.append(p)
    return found


def find_videos(inputs) -> list[Path]:
    """Files named, plus videos and rosbags found recursively in folders named.

    Found in a folder: video files (by ending), ROS 1 ``.bag`` files and ROS 2
    bag folders (holding ``metadata.yaml``). Order is stable: the inputs in
    the order given, a folder's recordings sorted.
    """
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        out.extend(_recordings_in(p) if p.is_dir() else [p])
    seen, unique = set(), []
    for p in out:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            unique.append(p)
    return unique
