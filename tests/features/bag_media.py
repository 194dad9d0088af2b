"""Rosbags written by the tests with ``rosbags`` from real frames (the carphone clip).

``write_bag(path, frames, times, ...)`` writes one camera topic as a ROS 1
``.bag`` (``storage="ros1"``) or a ROS 2 bag folder (``"sqlite3"``, ``"mcap"``),
as ``sensor_msgs/Image`` in a given encoding or as ``CompressedImage``.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

#: The bag's clock at its first message (any fixed time: frames are counted from it).
T0_NS = 1_700_000_000_000_000_000


def _typestore(storage: str):
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS1_NOETIC if storage == "ros1" else Stores.ROS2_HUMBLE)


def _pixels(rgb: np.ndarray, encoding: str) -> tuple[np.ndarray, int]:
    """(bytes, channels) of an RGB frame in a raw encoding."""
    if encoding == "rgb8":
        return rgb, 3
    if encoding == "bgr8":
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), 3
    if encoding == "mono8":
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), 1
    if encoding == "bgra8":
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2BGRA), 4
    raise ValueError(encoding)


def image_message(ts, rgb: np.ndarray, stamp_ns: int, *, encoding="rgb8", fmt=None):
    """A sensor_msgs Image (``encoding``) or, with ``fmt`` ("png"/"jpeg"), CompressedImage."""
    types = ts.types
    header_kw = {"stamp": types["builtin_interfaces/msg/Time"](
        sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), "frame_id": "camera"}  # fmt: skip
    if "seq" in types["std_msgs/msg/Header"].__dataclass_fields__:
        header_kw["seq"] = 0
    header = types["std_msgs/msg/Header"](**header_kw)
    if fmt is not None:
        ok, buf = cv2.imencode("." + fmt, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        msg = types["sensor_msgs/msg/CompressedImage"](header=header, format=fmt, data=buf.ravel())
        return "sensor_msgs/msg/CompressedImage", msg
    pixels, channels = _pixels(rgb, encoding)
    h, w = rgb.shape[:2]
    msg = types["sensor_msgs/msg/Image"](
        header=header, height=h, width=w, encoding=encoding, is_bigendian=0,
        step=w * channels, data=np.ascontiguousarray(pixels).ravel(),
    )  # fmt: skip
    return "sensor_msgs/msg/Image", msg


def write_bag(
    path: Path, frames, times, *, storage="sqlite3", topic="/camera/image_raw",
    encoding="rgb8", fmt=None, extra_topics=(),
) -> Path:  # fmt: skip
    """Write frames at ``T0_NS + times`` seconds on ``topic``; returns the bag's path.

    ``extra_topics``: (topic, text) pairs written as std_msgs/String at ``T0_NS``;
    ``topic=None`` writes no camera topic.
    """
    ts = _typestore(storage)
    ser = ts.serialize_ros1 if storage == "ros1" else ts.serialize_cdr
    if storage == "ros1":
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        writer = Writer(path, version=9, storage_plugin=plugin)
    msgtype = "sensor_msgs/msg/CompressedImage" if fmt else "sensor_msgs/msg/Image"
    with writer:
        conn = writer.add_connection(topic, msgtype, typestore=ts) if topic else None
        for name, text in extra_topics:
            c = writer.add_connection(name, "std_msgs/msg/String", typestore=ts)
            msg = ts.types["std_msgs/msg/String"](data=text)
            writer.write(c, T0_NS, ser(msg, "std_msgs/msg/String"))
        for rgb, t in zip(frames, times, strict=True):
            stamp = T0_NS + round(float(t) * 1e9)
            typ, msg = image_message(ts, rgb, stamp, encoding=encoding, fmt=fmt)
            writer.write(conn, stamp, ser(msg, typ))
    return path
