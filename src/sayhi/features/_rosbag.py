"""Reading camera frames from rosbags: ROS 1 ``.bag`` files and ROS 2 bag folders.

An I/O edge of ``sayhi.features`` beside :mod:`sayhi.features.video`, read
with the ``rosbags`` library (pure Python; no ROS installation). A
:class:`BagReader` yields what a :class:`~sayhi.features.video.VideoReader`
yields, ``(index, timestamp_s, rgb)``, so the 10 fps sampler and the
extractor take a bag as they take a video. The times are the bag's own
record time stamps, counted from the bag's first message (of any topic), so
``--start/--end`` and annotations are counted from where the recording starts.

Decoding a message into RGB (:func:`image_to_rgb`) is pure: it takes the
message's fields, never a file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from sayhi.errors import VideoError
from sayhi.features.video import MIN_SIDE_PX, VideoInfo, frames_look_gray, variable_rate

__all__ = ["IMAGE_TYPES", "BagReader", "is_bag", "image_to_rgb", "bag_topics"]

RAW = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"

#: Message types a camera topic may carry.
IMAGE_TYPES = (RAW, COMPRESSED)

# encoding -> (numpy dtype, channels, cv2 conversion to RGB or None)
_ENCODINGS = {
    "rgb8": ("u1", 3, None),
    "bgr8": ("u1", 3, "COLOR_BGR2RGB"),
    "rgba8": ("u1", 4, "COLOR_RGBA2RGB"),
    "bgra8": ("u1", 4, "COLOR_BGRA2RGB"),
    "mono8": ("u1", 1, "COLOR_GRAY2RGB"),
    "8UC1": ("u1", 1, "COLOR_GRAY2RGB"),
    "8UC3": ("u1", 3, "COLOR_BGR2RGB"),
    "mono16": ("u2", 1, "COLOR_GRAY2RGB"),
    "16UC1": ("u2", 1, "COLOR_GRAY2RGB"),
    "yuv422": ("u1", 2, "COLOR_YUV2RGB_UYVY"),
    "uyvy": ("u1", 2, "COLOR_YUV2RGB_UYVY"),
    "yuv422_yuy2": ("u1", 2, "COLOR_YUV2RGB_YUY2"),
    "yuyv": ("u1", 2, "COLOR_YUV2RGB_YUY2"),
    "bayer_rggb8": ("u1", 1, "COLOR_BayerBG2RGB"),
    "bayer_bggr8": ("u1", 1, "COLOR_BayerRG2RGB"),
    "bayer_gbrg8": ("u1", 1, "COLOR_BayerGR2RGB"),
    "bayer_grbg8": ("u1", 1, "COLOR_BayerGB2RGB"),
}

#: Encodings a raw ``sensor_msgs/Image`` may have.
ENCODINGS = tuple(_ENCODINGS)


def is_bag(path: str | os.PathLike) -> bool:
    """True for a ROS 1 ``.bag`` file or a ROS 2 bag folder (one holding ``metadata.yaml``)."""
    p = Path(path)
    return (p.suffix.lower() == ".bag" and not p.is_dir()) or (p / "metadata.yaml").is_file()


def _rgb_of_raw(msg) -> np.ndarray:
    from sayhi.features.video import _cv2

    enc = str(msg.encoding)
    if enc not in _ENCODINGS:
        raise ValueError(f"image encoding {enc!r} is not one sayhi reads ({', '.join(ENCODINGS)})")
    dtype, channels, conversion = _ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    dt = np.dtype(dtype).newbyteorder(">" if msg.is_bigendian else "<")
    row_bytes = w * channels * dt.itemsize
    data = np.asarray(msg.data, dtype=np.uint8)
    if step < row_bytes or data.size < h * step:
        raise ValueError(f"image data too short for {w}x{h} {enc} (step {step}, {data.size} bytes)")
    rows = data[: h * step].reshape(h, step)[:, :row_bytes]
    img = np.ascontiguousarray(rows).view(dt).reshape(h, w, channels)
    if dt.itemsize == 2:  # 16-bit depth or mono: scale to 8 bits over its own range
        img = (img.astype(np.float64) * (255.0 / max(int(img.max()), 1))).astype(np.uint8)
    if conversion is None:
        return np.ascontiguousarray(img)
    cv2 = _cv2()
    return cv2.cvtColor(img if channels > 1 else img[..., 0], getattr(cv2, conversion))


def _rgb_of_compressed(msg) -> np.ndarray:
    from sayhi.features.video import _cv2

    cv2 = _cv2()
    bgr = cv2.imdecode(np.asarray(msg.data, dtype=np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"compressed image (format {msg.format!r}) could not be decoded")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def image_to_rgb(msg, msgtype: str) -> np.ndarray:
    """A ``sensor_msgs/Image`` or ``CompressedImage`` message as (H, W, 3) uint8 RGB.

    Raises
    ------
    ValueError
        An encoding sayhi does not read, data shorter than the header says,
        or compressed data that does not decode.
    """
    return _rgb_of_compressed(msg) if msgtype == COMPRESSED else _rgb_of_raw(msg)


def _open_reader(path: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if not path.exists():
        raise VideoError(f"bag '{path}' does not exist")
    if not path.is_dir() and path.stat().st_size == 0:
        raise VideoError(f"bag '{path}' is empty (0 bytes)")
    reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
    try:
        reader.open()
    except Exception as exc:  # rosbags raises its own error classes and KeyError/OSError
        raise VideoError(
            f"bag '{path}' could not be read: {exc} (damaged or not a rosbag?)"
        ) from exc
    return reader


def bag_topics(path: str | os.PathLike) -> dict[str, str]:
    """Every topic of a bag and its message type, e.g. ``{"/camera/image_raw": "sensor_msgs/msg/Image"}``.

    Raises
    ------
    VideoError
        If the bag is missing, empty or cannot be read.
    """
    reader = _open_reader(Path(path))
    try:
        return {c.topic: c.msgtype for c in reader.connections}
    finally:
        reader.close()


def _listing(topics: dict[str, str]) -> str:
    return ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())) or "none"


def choose_topic(path: Path, topics: dict[str, str], topic: str | None) -> str:
    """The camera topic to read: ``topic``, or the bag's only image topic.

    Raises
    ------
    VideoError
        The topic is not in the bag, is not an image topic, or none was
        given and the bag has no image topic or several; the message lists
        the bag's topics.
    """
    if topic is not None:
        if topic not in topics:
            raise VideoError(f"bag '{path}' has no topic {topic!r}; its topics: {_listing(topics)}")
        if topics[topic] not in IMAGE_TYPES:
            raise VideoError(
                f"bag '{path}': topic {topic!r} carries {topics[topic]}, not sensor_msgs/Image "
                "or sensor_msgs/CompressedImage"
            )
        return topic
    images = {t: m for t, m in topics.items() if m in IMAGE_TYPES}
    if len(images) == 1:
        return next(iter(images))
    if not images:
        raise VideoError(f"bag '{path}' has no image topic; its topics: {_listing(topics)}")
    raise VideoError(
        f"bag '{path}' has {len(images)} image topics ({_listing(images)}); choose one with --topic"
    )


class BagReader:
    """Frames of one camera topic of a bag, in order, as ``(index, timestamp_s, rgb)``.

    Parameters
    ----------
    path : path-like
        A ROS 1 ``.bag`` file or a ROS 2 bag folder (sqlite3 or MCAP storage).
    topic : str, optional
        The camera topic; default: the bag's only image topic.
    min_side_px : int
        Smaller frames are refused, as for videos.

    Attributes
    ----------
    info : VideoInfo
        Size of the first frame, the topic's mean rate and message count.
    topic : str

    Raises
    ------
    VideoError
        Missing, empty or unreadable bag; a topic that is not there or not
        an image topic (see :func:`choose_topic`); a topic without messages;
        frames that do not decode or are too small.
    """

    def __init__(
        self, path: str | os.PathLike, *, topic: str | None = None, min_side_px: int = MIN_SIDE_PX
    ):
        self.path = Path(path)
        self._reader = _open_reader(self.path)
        try:
            topics = {c.topic: c.msgtype for c in self._reader.connections}
            self.topic = choose_topic(self.path, topics, topic)
            self._connections = [c for c in self._reader.connections if c.topic == self.topic]
            self.info = self._probe(min_side_px)
        except BaseException:
            self.close()
            raise
        self.n_read = 0
        self.grayscale = True
        self.intervals: list[float] = []

    def _messages(self) -> Iterator[tuple[float, np.ndarray]]:
        start = self._reader.start_time
        for conn, stamp, raw in self._reader.messages(connections=self._connections):
            try:
                msg = self._reader.deserialize(raw, conn.msgtype)
                rgb = image_to_rgb(msg, conn.msgtype)
            except Exception as exc:  # a damaged message: say which, in the bag's terms
                t = (stamp - start) / 1e9
                raise VideoError(
                    f"bag '{self.path}': the {self.topic} message at {t:.3f} s could not be "
                    f"decoded ({exc})"
                ) from exc
            yield (stamp - start) / 1e9, rgb

    def _probe(self, min_side_px: int) -> VideoInfo:
        n = sum(c.msgcount for c in self._connections)
        first = next(self._messages(), None)
        if first is None:
            raise VideoError(f"bag '{self.path}': topic {self.topic!r} has no messages")
        h, w = first[1].shape[:2]
        if min(w, h) < min_side_px:
            raise VideoError(
                f"bag '{self.path}': frames of {self.topic} are too small ({w}x{h}); frames "
                f"must be at least {min_side_px} px on each side"
            )
        span = (self._reader.end_time - self._reader.start_time) / 1e9
        fps = (n - 1) / span if n > 1 and span > 0 else 0.0
        return VideoInfo(self.path, int(w), int(h), float(fps), int(n))

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __iter__(self) -> Iterator[tuple[int, float, np.ndarray]]:
        if self._reader is None:
            raise VideoError(f"bag '{self.path}' is closed")
        last = None
        for t, rgb in self._messages():
            if last is not None and t <= last:
                t = last + 1e-6  # two messages in the same nanosecond: keep time moving
            if last is not None:
                self.intervals.append(t - last)
            last = t
            index = self.n_read
            if self.grayscale and index % 10 == 0:
                self.grayscale = frames_look_gray(rgb)
            self.n_read += 1
            yield index, t, rgb

    @property
    def variable_rate(self) -> bool:
        """True when message intervals vary by more than half the median interval."""
        return variable_rate(self.intervals)
