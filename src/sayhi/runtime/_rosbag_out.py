"""Recorded sessions out as a ROS 2 bag: ``sayhi dataset to-rosbag``.

Every session folder under a ``sayhi run`` log (``session.jsonl``) gives its
records as messages (:mod:`sayhi.runtime._ros_msgs`): decisions with their
scores on ``/sayhi/decision``, ``/sayhi/commit``, ``/sayhi/greeting``,
``/sayhi/utterance``, and the other records on ``/sayhi/events``, each
stamped with the record's wall-clock time. Written with ``rosbags`` (format
version 9, sqlite3 or MCAP storage), so ``ros2 bag play`` (Iron and later)
and ``rosbags`` read it; the ``sayhi_msgs`` definitions travel in the bag.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections import Counter
from pathlib import Path

from sayhi.errors import DatasetError
from sayhi.runtime._ros_msgs import build_message, record_message, typestore
from sayhi.runtime.recording import LOG_FILE, _read_log

__all__ = ["sessions_to_rosbag", "STORAGES"]

STORAGES = ("sqlite3", "mcap")


def _messages(log_root: Path) -> list[tuple[str, str, dict, int]]:
    """Every record of every session as ``(topic, msgtype, fields, stamp_ns)``, in time order."""
    folders = sorted(p for p in log_root.glob("*") if (p / LOG_FILE).is_file())
    if not folders:
        raise DatasetError(f"'{log_root}' holds no recorded session (no */{LOG_FILE})")
    out = []
    for folder in folders:
        for n, record in enumerate(_read_log(folder), 1):
            try:
                out.append(record_message(record, folder.name))
            except (KeyError, TypeError, ValueError) as exc:
                raise DatasetError(
                    f"'{folder / LOG_FILE}', record {n}: not a sayhi record ({exc!r})"
                ) from exc
    return sorted(out, key=lambda m: m[3])


def _write(path: Path, messages, storage: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    connections = {}
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        for topic, msgtype, fields, stamp in messages:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            raw = store.serialize_cdr(build_message(msgtype, fields), msgtype)
            writer.write(connections[topic], stamp, raw)


def sessions_to_rosbag(
    log_root: str | os.PathLike, out: str | os.PathLike, *, storage: str = "sqlite3"
) -> Counter:
    """Write every recorded session under ``log_root`` as one ROS 2 bag folder at ``out``.

    Parameters
    ----------
    log_root : path-like
        The log folder of ``sayhi run``.
    out : path-like
        The bag folder to create; it must not exist.
    storage : {"sqlite3", "mcap"}

    Returns
    -------
    Counter
        Messages written per topic.

    Raises
    ------
    DatasetError
        No session under ``log_root``, a record that is not sayhi's, or
        ``out`` exists. Nothing is left at ``out`` on an error.
    """
    root, out = Path(log_root), Path(out)
    if storage not in STORAGES:
        raise DatasetError(f"storage must be one of {list(STORAGES)}, got {storage!r}")
    if not root.is_dir():
        raise DatasetError(f"log folder '{root}' does not exist")
    if out.exists():
        raise DatasetError(f"'{out}' already exists; to-rosbag writes a new bag")
    messages = _messages(root)
    out.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".tmp"))
    try:
        _write(scratch / out.name, messages, storage)
        os.replace(scratch / out.name, out)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return Counter(topic for topic, *_ in messages)
