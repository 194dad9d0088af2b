"""sayhi's ROS messages and how a station's records become them: pure.

The bag that ``sayhi dataset to-rosbag`` writes and the live rosbridge
adapter speak the same messages. Where a standard type fits it is used
(``std_msgs/String`` for the robot's text and for records without a type of
their own, ROS4HRI's ``hri_msgs/EngagementLevel`` and ``hri_msgs/IdsList``
live); the rest are the ``sayhi_msgs`` definitions below (:data:`MSG_DEFS`),
shipped as ``.msg`` text so a bag carries them and a ROS workspace can build
them (docs/ros.md).

Every function here turns a record's ``data`` (docs/runtime-events.md) into a
plain ``dict`` of message fields, which rosbridge sends as JSON and
:func:`build_message` turns into a ``rosbags`` message for a bag.
"""

from __future__ import annotations

import datetime as dt
import json
from functools import cache

__all__ = ["MSG_DEFS", "TOPICS", "record_message", "build_message", "typestore", "stamp_of"]

_HEADER = "std_msgs/Header header\nstring session_id\n"

#: ``sayhi_msgs`` message definitions (ROS 2 ``.msg`` syntax).
MSG_DEFS = {
    "sayhi_msgs/msg/Decision": _HEADER + (
        "# one decision of the timing policy, every frame at 10 fps\n"
        "uint32 frame\n"
        "float64 t  # seconds since the session started\n"
        "string action  # wait | speak | listen: what the station acted on\n"
        "string policy_action  # the policy's own decision\n"
        "float32 score_wait\nfloat32 score_speak\nfloat32 score_listen\n"
        "bool forecasted\n"
    ),
    "sayhi_msgs/msg/Commit": _HEADER + (
        "# the robot acts: starts listening or greeting\n"
        "string action  # listen | greet\nuint32 frame\nfloat64 t\n"
        "string why  # policy | user_speaking | listen_timeout\n"
    ),
    "sayhi_msgs/msg/Greeting": _HEADER + (
        "# the greeting chosen\n"
        "string text\nstring greeting_type\nstring language\n"
        "string opener  # robot | user\nfloat64 t\n"
    ),
    "sayhi_msgs/msg/Utterance": _HEADER + (
        "# words said in a session, by the visitor or the robot\n"
        "string speaker\nstring text\nstring language\nfloat32 asr_confidence\n"
        "float64 t\nbool answer  # the back-end's own answer, as said\n"
    ),
}  # fmt: skip

STRING = "std_msgs/msg/String"

#: record type -> (topic, message type); any other record goes to /sayhi/events.
TOPICS = {
    "timing_decision": ("/sayhi/decision", "sayhi_msgs/msg/Decision"),
    "commit": ("/sayhi/commit", "sayhi_msgs/msg/Commit"),
    "greeting": ("/sayhi/greeting", "sayhi_msgs/msg/Greeting"),
    "utterance": ("/sayhi/utterance", "sayhi_msgs/msg/Utterance"),
}
EVENTS_TOPIC = "/sayhi/events"


def stamp_of(at: str) -> int:
    """Nanoseconds since the epoch of an ISO time (``at`` of a record; UTC when naive)."""
    when = dt.datetime.fromisoformat(at)
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.UTC)
    delta = when - dt.datetime(1970, 1, 1, tzinfo=dt.UTC)
    return (delta.days * 86400 + delta.seconds) * 10**9 + delta.microseconds * 1000


def header(stamp_ns: int, frame_id: str = "") -> dict:
    """A ``std_msgs/Header`` as fields."""
    return {"stamp": {"sec": stamp_ns // 10**9, "nanosec": stamp_ns % 10**9}, "frame_id": frame_id}


def _num(value, default=0.0) -> float:
    return default if value is None else float(value)


def decision_fields(data: dict) -> dict:
    """A ``timing_decision`` record's data as ``sayhi_msgs/Decision`` fields (no header)."""
    scores = data.get("scores") or {}
    return {
        "frame": int(data.get("frame", 0)), "t": _num(data.get("t")),
        "action": str(data.get("action", "")),
        "policy_action": str(data.get("policy_action") or data.get("action", "")),
        **{f"score_{k}": _num(scores.get(k)) for k in ("wait", "speak", "listen")},
        "forecasted": bool(data.get("forecasted", False)),
    }  # fmt: skip


def _commit(data: dict) -> dict:
    return {"action": str(data.get("action", "")), "frame": int(data.get("frame", 0)),
            "t": _num(data.get("t")), "why": str(data.get("why", ""))}  # fmt: skip


def _greeting(data: dict) -> dict:
    return {"text": str(data.get("text", "")), "greeting_type": str(data.get("type", "")),
            "language": str(data.get("language") or ""), "opener": str(data.get("opener", "")),
            "t": _num(data.get("t"))}  # fmt: skip


def _utterance(data: dict) -> dict:
    return {"speaker": str(data.get("speaker", "")), "text": str(data.get("text", "")),
            "language": str(data.get("language") or ""),
            "asr_confidence": _num(data.get("asr_confidence"), float("nan")),
            "t": _num(data.get("t")), "answer": bool(data.get("answer", False))}  # fmt: skip


_FIELDS = {"timing_decision": decision_fields, "commit": _commit, "greeting": _greeting,
           "utterance": _utterance}  # fmt: skip


def record_message(record: dict, session_id: str) -> tuple[str, str, dict, int]:
    """One log record ``{n, type, at, data}`` as ``(topic, msgtype, fields, stamp_ns)``.

    Records of the four typed topics become ``sayhi_msgs``; every other one
    a ``std_msgs/String`` on ``/sayhi/events`` holding ``{"session_id",
    "type", "data"}`` as JSON.
    """
    kind, data = str(record["type"]), dict(record.get("data") or {})
    stamp = stamp_of(str(record["at"]))
    if kind in TOPICS:
        topic, msgtype = TOPICS[kind]
        fields = {"header": header(stamp), "session_id": session_id, **_FIELDS[kind](data)}
        return topic, msgtype, fields, stamp
    text = json.dumps({"session_id": session_id, "type": kind, "data": data}, sort_keys=True)
    return EVENTS_TOPIC, STRING, {"data": text}, stamp


@cache
def typestore():
    """A ``rosbags`` type store: ROS 2 Humble's standard types plus ``sayhi_msgs``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in MSG_DEFS.items():
        store.register(get_types_from_msg(text, name))
    return store


def build_message(msgtype: str, fields: dict):
    """A ``rosbags`` message object of ``msgtype`` from plain fields (nested dicts for headers)."""
    store = typestore()
    cls = store.types[msgtype]
    kwargs = dict(fields)
    if "header" in kwargs:
        h = kwargs["header"]
        stamp = store.types["builtin_interfaces/msg/Time"](**h["stamp"])
        kwargs["header"] = store.types["std_msgs/msg/Header"](stamp=stamp, frame_id=h["frame_id"])
    return cls(**kwargs)
