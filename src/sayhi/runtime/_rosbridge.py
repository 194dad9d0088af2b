"""A robot on ROS, reached over rosbridge (v2 JSON protocol) with ``roslibpy``.

``rosbridge://HOST[:9090]`` opens a :class:`RosbridgeRobot`. It speaks and
hears through topics, in ROS4HRI's terms where they exist (docs/ros.md):

- says: ``std_msgs/String`` on ``/tts/say``; the robot's ``std_msgs/Bool``
  on ``/tts/is_speaking`` going false ends the say (``speech_done``); with
  ``speaking=`` empty, a say ends after an estimate of its length;
- a say the bridge refuses (a ``status`` message of level ``error`` naming
  the publish) is ``say_failed``;
- hears: ``hri_msgs/LiveSpeech`` (its ``final`` text) or ``std_msgs/String``
  on ``/humans/voices/anonymous_speaker/speech``, and ``std_msgs/Bool`` on
  ``.../is_speaking`` for the visitor's voice activity;
- tells the robot: ``/sayhi/listening`` (``std_msgs/Bool``), ``/sayhi/attend``
  and ``/sayhi/gesture`` (``std_msgs/String``), ``/sayhi/led``
  (``std_msgs/ColorRGBA``), ``/tts/stop`` (``std_msgs/Empty``);
- publishes the station's records (:meth:`RosbridgeRobot.on_record`, a sink
  of the loop): ``/sayhi/decision`` (``sayhi_msgs/Decision``, scores
  included), ``/humans/persons/tracked`` (``hri_msgs/IdsList``) and
  ``/humans/persons/<id>/engagement_status`` (``hri_msgs/EngagementLevel``).

Every call returns at once: messages are handed to roslibpy's event loop.
A heartbeat (``/rosapi/get_time``, which rosbridge's launch file starts)
finds a hung bridge: unanswered within ``timeout_s``, the link is given up
(``disconnected``; a say under way ends in ``say_failed``) until
:meth:`connect` is called again.
"""

from __future__ import annotations

import collections
import threading
import time
from urllib.parse import parse_qs, urlsplit

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime._robot import RobotEvent
from sayhi.runtime._ros_msgs import decision_fields, header

__all__ = ["RosbridgeRobot", "RosbridgeCamera", "open_url", "engagement_level", "ENGAGEMENT"]

DEFAULT_PORT = 9090

#: hri_msgs/EngagementLevel's levels.
ENGAGEMENT = {"UNKNOWN": 0, "DISENGAGED": 1, "ENGAGING": 2, "ENGAGED": 3, "DISENGAGING": 4}

#: topic option -> (default topic, message type)
TOPICS = {
    "say": ("/tts/say", "std_msgs/msg/String"),
    "speaking": ("/tts/is_speaking", "std_msgs/msg/Bool"),
    "stop": ("/tts/stop", "std_msgs/msg/Empty"),
    "speech": ("/humans/voices/anonymous_speaker/speech", "hri_msgs/msg/LiveSpeech"),
    "voice": ("/humans/voices/anonymous_speaker/is_speaking", "std_msgs/msg/Bool"),
    "listening": ("/sayhi/listening", "std_msgs/msg/Bool"),
    "attend": ("/sayhi/attend", "std_msgs/msg/String"),
    "gesture": ("/sayhi/gesture", "std_msgs/msg/String"),
    "led": ("/sayhi/led", "std_msgs/msg/ColorRGBA"),
    "decision": ("/sayhi/decision", "sayhi_msgs/msg/Decision"),
    "tracked": ("/humans/persons/tracked", "hri_msgs/msg/IdsList"),
}
_OUT = ("say", "stop", "listening", "attend", "gesture", "led", "decision", "tracked")


def engagement_level(record_type: str, data: dict) -> int | None:
    """The ROS4HRI engagement a station record says, or None when it says none.

    A decision to wait while the session is open is ``ENGAGING`` (the
    visitor approaches), to speak or listen ``ENGAGED``; a commit is
    ``ENGAGED``; the end of a session ``DISENGAGED``.
    """
    if record_type == "timing_decision":
        return ENGAGEMENT["ENGAGING" if data.get("action") == "wait" else "ENGAGED"]
    if record_type == "commit":
        return ENGAGEMENT["ENGAGED"]
    if record_type == "session_end":
        return ENGAGEMENT["DISENGAGED"]
    return None


def person_id(session_id: str) -> str:
    """The ROS4HRI person id of a session's visitor (no name: the session id's first 8 characters)."""
    return "s" + "".join(c for c in session_id if c.isalnum())[:8]


def _now_header() -> dict:
    return header(time.time_ns())


def _speech_text(msg: dict) -> str:
    return str(msg.get("final") if "final" in msg else msg.get("data", "")).strip()


class RosbridgeRobot:
    """A :class:`~sayhi.runtime.Robot` behind a rosbridge server.

    Parameters
    ----------
    host : str
    port : int
    timeout_s : float
        How long connect, the heartbeat and a say may go unanswered.
    heartbeat_s : float
        How often the bridge is asked the time.
    no_speech_timeout_s : float
        A listen with nothing heard for this long ends in ``user_silent``.
    topics : dict, optional
        Topic names by option (see :data:`TOPICS`); an empty ``speaking``
        ends each say after ``seconds_per_word``.
    seconds_per_word : float
    """

    def __init__(self, host: str, port: int = DEFAULT_PORT, *, timeout_s: float = 2.0,
                 heartbeat_s: float = 1.0, no_speech_timeout_s: float = 8.0,
                 topics: dict | None = None, seconds_per_word: float = 0.4):  # fmt: skip
        unknown = sorted(set(topics or {}) - set(TOPICS))
        if unknown:
            raise ConfigError(
                f"rosbridge: unknown topic option(s) {unknown}; known: {sorted(TOPICS)}"
            )
        if not (timeout_s > 0 and heartbeat_s > 0):
            raise ConfigError("rosbridge: timeout_s and heartbeat_s must be positive")
        self.host, self.port = host, int(port)
        self.timeout_s, self.heartbeat_s = float(timeout_s), float(heartbeat_s)
        self.no_speech_timeout_s = float(no_speech_timeout_s)
        self.seconds_per_word = float(seconds_per_word)
        self.topics = {k: (topics or {}).get(k, d) for k, (d, _) in TOPICS.items()}
        self._lock = threading.RLock()
        self._events: collections.deque[RobotEvent] = collections.deque()
        self._ros = None
        self._up = False
        self._says: collections.OrderedDict[str, tuple[str, float]] = collections.OrderedDict()
        self._listening_since: float | None = None
        self._heard_at = 0.0
        self._ids = 0
        self._tracked: set[str] = set()
        self._advertised: set[str] = set()
        self._asked: float | None = None  # when the unanswered heartbeat was sent
        self._stop = threading.Event()
        self._watch: threading.Thread | None = None

    # ------------------------------------------------------------ link
    def connect(self) -> None:
        """Open the link (a no-op when up); RobotError when not reachable within ``timeout_s``."""
        with self._lock:
            if self._up:
                return
        ros = self._open()
        with self._lock:
            self._ros, self._up, self._asked = ros, True, None
            self._advertised = set()
            self._events.append(RobotEvent("connected"))
        self._start_watch()

    def _open(self):
        why = f"no answer within {self.timeout_s:g} s"
        ros = None
        try:
            # one deadline for opening and answering; the bridge handles a
            # connection's messages in order: once it answers the time, the
            # advertisements and subscriptions are in place
            ros, deadline = _connect(self.host, self.port, self.timeout_s)
            ok = ros is not None and self._setup(ros)
            ok = ok and self._ask_time(ros, deadline - time.monotonic())
        except Exception as exc:  # roslibpy's own errors while opening
            ok, why = False, str(exc)
        if not ok:
            if ros is not None:
                _drop(ros)
            raise RobotError(f"rosbridge at {self.host}:{self.port} not reachable ({why})")
        return ros

    def _ask_time(self, ros, timeout_s: float) -> bool:
        import roslibpy

        answered = threading.Event()
        roslibpy.Service(ros, "/rosapi/get_time", "rosapi/GetTime").call(
            roslibpy.ServiceRequest({}), lambda _: answered.set(), lambda _: answered.set()
        )
        return answered.wait(max(timeout_s, 0.0))

    def _setup(self, ros) -> bool:
        """Handlers, advertisements and subscriptions of a new connection; False if it is gone."""
        import roslibpy

        if not _install_handlers(ros, self._on_status, self.timeout_s):
            return False
        ros.on("close", lambda *_: self._down("the rosbridge connection closed", ros))
        for key in _OUT:
            ros.send_on_ready(roslibpy.Message({"op": "advertise", "topic": self.topics[key],
                                                "type": TOPICS[key][1]}))  # fmt: skip
        for key, callback in (("speech", self._on_speech), ("voice", self._on_voice),
                              ("speaking", self._on_speaking)):  # fmt: skip
            if self.topics[key]:
                roslibpy.Topic(ros, self.topics[key], TOPICS[key][1]).subscribe(callback)
        return True

    def close(self) -> None:
        self._stop.set()
        if self._watch is not None and self._watch is not threading.current_thread():
            self._watch.join(timeout=2.0)
        with self._lock:
            ros, self._ros, self._up = self._ros, None, False
        if ros is not None:
            _drop(ros)

    def _down(self, why: str, ros=None) -> None:
        """Give the link up once: ``disconnected``, and every say under way ``say_failed``."""
        with self._lock:
            if not self._up or (ros is not None and ros is not self._ros):
                return
            self._up = False
            ros, self._ros = self._ros, None
            self._events.append(RobotEvent("disconnected", why))
            for text, _ in self._says.values():
                self._events.append(RobotEvent("say_failed", text, reason=why))
            self._says.clear()
            self._listening_since = None
        if ros is not None:
            threading.Thread(target=_drop, args=(ros,), daemon=True).start()

    # ------------------------------------------------------------ watch
    def _start_watch(self) -> None:
        if self._watch is not None and self._watch.is_alive():
            return
        self._stop.clear()
        self._watch = threading.Thread(target=self._run_watch, name="rosbridge-watch", daemon=True)
        self._watch.start()

    def _run_watch(self) -> None:
        next_beat = time.monotonic()
        while not self._stop.wait(0.02):
            now = time.monotonic()
            with self._lock:
                up, asked, ros = self._up, self._asked, self._ros
            if not up:
                continue
            if asked is not None and now - asked > self.timeout_s:
                self._down(f"rosbridge did not answer within {self.timeout_s:g} s")
                continue
            if asked is None and now >= next_beat:
                next_beat = now + self.heartbeat_s
                self._beat(ros, now)
            self._timeouts(now)

    def _beat(self, ros, now: float) -> None:
        import roslibpy

        with self._lock:
            self._asked = now

        def answered(*_):
            with self._lock:
                if self._ros is ros:
                    self._asked = None

        roslibpy.Service(ros, "/rosapi/get_time", "rosapi/GetTime").call(
            roslibpy.ServiceRequest({}), answered, answered
        )

    def _timeouts(self, now: float) -> None:
        with self._lock:
            since = self._listening_since
            if since is not None and now - max(since, self._heard_at) > self.no_speech_timeout_s:
                self._listening_since = None
                self._events.append(RobotEvent("user_silent"))
            if not self.topics["speaking"]:
                for key, (text, started) in list(self._says.items()):
                    if now - started >= self.seconds_per_word * max(1, len(text.split())):
                        self._finish_say(key)

    # ------------------------------------------------------------ incoming
    def _on_status(self, message) -> None:
        if message.get("level") != "error":
            return
        with self._lock:
            say = self._says.pop(str(message.get("id")), None)
            if say is not None:
                self._events.append(RobotEvent("say_failed", say[0],
                                               reason=str(message.get("msg", "refused"))))  # fmt: skip

    def _on_speech(self, msg: dict) -> None:
        text = _speech_text(msg)
        if not text:
            return
        with self._lock:
            self._heard_at = time.monotonic()
            if self._listening_since is None:
                return
            self._listening_since = None
            conf = msg.get("confidence")
            self._events.append(RobotEvent("heard", text, language=msg.get("locale") or None,
                                           confidence=float(conf) if conf is not None else None))  # fmt: skip

    def _on_voice(self, msg: dict) -> None:
        with self._lock:
            self._heard_at = time.monotonic()
            self._events.append(RobotEvent("user_speaking" if msg.get("data") else "user_silent"))

    def _on_speaking(self, msg: dict) -> None:
        if not msg.get("data"):
            with self._lock:
                if self._says:
                    self._finish_say(next(iter(self._says)))

    def _finish_say(self, key: str) -> None:
        text, _ = self._says.pop(key)
        self._events.append(RobotEvent("speech_done", text))

    # ------------------------------------------------------------ calls
    def _publish(self, key: str, msg: dict) -> str:
        import roslibpy

        with self._lock:
            if not self._up or self._ros is None:
                raise RobotError(f"rosbridge at {self.host}:{self.port} not connected; "
                                 "call connect() to retry")  # fmt: skip
            self._ids += 1
            pid = f"publish:{self.topics[key]}:{self._ids}"
            self._ros.send_on_ready(roslibpy.Message({"op": "publish", "id": pid,
                                                      "topic": self.topics[key], "msg": msg}))  # fmt: skip
            return pid

    def say(self, text: str, language: str | None = None) -> None:
        with self._lock:
            pid = self._publish("say", {"data": text})
            self._says[pid] = (text, time.monotonic())

    def stop_speaking(self) -> None:
        """Ask the robot to stop; its ``is_speaking`` false ends the say (at once without one)."""
        with self._lock:
            self._publish("stop", {})
            if not self.topics["speaking"]:
                for key in list(self._says):
                    self._finish_say(key)

    def listen(self, language: str | None = None) -> None:
        with self._lock:
            self._publish("listening", {"data": True})
            self._listening_since = time.monotonic()

    def stop_listening(self) -> None:
        with self._lock:
            self._publish("listening", {"data": False})
            self._listening_since = None

    def attend(self, target: str | None = None) -> None:
        self._publish("attend", {"data": "closest" if target is None else str(target)})

    def led(self, rgb: tuple[int, int, int]) -> None:
        r, g, b = (max(0, min(255, int(c))) / 255.0 for c in rgb)
        self._publish("led", {"r": r, "g": g, "b": b, "a": 1.0})

    def gesture(self, name: str) -> None:
        self._publish("gesture", {"data": str(name)})

    def poll(self) -> list[RobotEvent]:
        with self._lock:
            out = list(self._events)
            self._events.clear()
            return out

    # ------------------------------------------------------------ the station's records
    def on_record(self, record) -> None:
        """Publish a station record (a loop sink): decisions, tracked persons, engagement.

        Never raises: while the link is down the records are dropped (they
        are in the session's log).
        """
        try:
            self._publish_record(record)
        except RobotError:
            pass

    def _publish_record(self, record) -> None:
        sid = getattr(record, "session_id", None)
        if sid is None:
            return
        data = record.data or {}
        if record.type == "timing_decision":
            self._publish("decision", {"header": _now_header(), "session_id": sid,
                                       **decision_fields(data)})  # fmt: skip
        level = engagement_level(record.type, data)
        if level is None:
            return
        pid = person_id(sid)
        tracked = self._tracked | {pid} if record.type != "session_end" else self._tracked - {pid}
        if tracked != self._tracked or record.type == "session_start":
            self._tracked = tracked
            self._publish("tracked", {"header": _now_header(), "ids": sorted(tracked)})
        self._publish_engagement(pid, level)

    def _publish_engagement(self, pid: str, level: int) -> None:
        import roslibpy

        topic = f"/humans/persons/{pid}/engagement_status"
        with self._lock:
            if not self._up or self._ros is None:
                return
            if topic not in self._advertised:
                self._advertised.add(topic)
                self._ros.send_on_ready(roslibpy.Message({"op": "advertise", "topic": topic,
                                                          "type": "hri_msgs/msg/EngagementLevel"}))  # fmt: skip
            self._ros.send_on_ready(roslibpy.Message({
                "op": "publish", "topic": topic,
                "msg": {"header": _now_header(), "level": int(level)},
            }))  # fmt: skip


def _install_handlers(ros, on_status, timeout_s: float) -> bool:
    """Handle the protocol's ``status`` and ``fragment`` ops on a connection; False if gone.

    roslibpy leaves both unhandled ("status" is registered as None, which
    ``register_message_handlers`` refuses to replace), so they are set in
    its table directly.
    """
    installed = threading.Event()

    def install(proto):
        fragments: dict[str, dict[int, str]] = {}
        proto._message_handlers["status"] = on_status
        proto._message_handlers["fragment"] = lambda m: _on_fragment(proto, fragments, m)
        installed.set()

    ros.factory.on_ready(install)
    return installed.wait(timeout_s)


def _on_fragment(proto, store: dict, message) -> None:
    """Reassemble a fragmented message (``{op: fragment, id, data, num, total}``) and handle it."""
    parts = store.setdefault(str(message["id"]), {})
    parts[int(message["num"])] = str(message["data"])
    if len(parts) == int(message["total"]):
        del store[str(message["id"])]
        proto.on_message("".join(parts[i] for i in range(len(parts))).encode("utf8"))


def _connect(host: str, port: int, timeout_s: float):
    """``(connection, deadline)``: a roslibpy connection (None when not open within
    ``timeout_s``) and the monotonic time ``timeout_s`` after the attempt began."""
    import roslibpy

    # The first Ros of a process loads autobahn and starts roslibpy's loop
    # (about 0.5 s here): the client's time, not the bridge's, so the
    # deadline starts after it.
    ros = roslibpy.Ros(host, port, transport="asyncio")
    deadline = time.monotonic() + timeout_s
    ready = threading.Event()
    ros.on_ready(lambda *_: ready.set(), run_in_thread=False)
    if ready.wait(timeout_s):
        return ros, deadline
    _drop(ros)
    return None, deadline


def _drop(ros) -> None:
    """Close a roslibpy connection without its reconnecting."""
    try:
        ros.factory._stop = True  # roslibpy's asyncio factory: no reconnect after this
        if ros.is_connected:
            ros.close(timeout=1.0)
    except Exception:  # closing a dead link: nothing more to do
        pass


def open_url(url: str, **options) -> RosbridgeRobot:
    """``rosbridge://HOST[:PORT][?say=/tts/say&speech=/asr/text&...]`` (topics by option name)."""
    parts = urlsplit(url)
    if not parts.hostname:
        raise ConfigError(f"robot {url!r}: expected rosbridge://HOST[:PORT]")
    query = {k: v[-1] for k, v in parse_qs(parts.query, keep_blank_values=True).items()}
    topics = {**options.pop("topics", {}), **query}
    return RosbridgeRobot(parts.hostname, parts.port or DEFAULT_PORT, topics=topics, **options)


class RosbridgeCamera:
    """Frames of a ROS camera topic over rosbridge; :meth:`read` gives the newest, as a camera.

    ``rosbridge://HOST[:PORT]/camera/image_raw`` (``sensor_msgs/Image``) or
    ``.../compressed`` (``sensor_msgs/CompressedImage``). Frames are stamped
    with ``time.monotonic()`` when they arrive; each is served at most once.

    Raises
    ------
    VideoError
        If the bridge does not open within ``timeout_s``, or (from
        :meth:`read`) no new frame comes in time or a frame does not decode.
    """

    def __init__(self, url: str, *, timeout_s: float = 2.0):
        import roslibpy

        from sayhi.errors import VideoError

        parts = urlsplit(url)
        self.source, self.topic = url, parts.path
        if not parts.hostname or not parts.path.strip("/"):
            raise VideoError(f"camera {url!r}: expected rosbridge://HOST[:PORT]/TOPIC")
        compressed = parts.path.rstrip("/").endswith("/compressed")
        self.msgtype = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
        self._cond = threading.Condition()
        self._frame: tuple[float, dict] | None = None
        self._served: float | None = None
        self._ros, _ = _connect(parts.hostname, parts.port or DEFAULT_PORT, timeout_s)
        if self._ros is None or not _install_handlers(self._ros, lambda m: None, timeout_s):
            raise VideoError(
                f"camera {url!r} could not be opened (no rosbridge within {timeout_s:g} s)"
            )
        roslibpy.Topic(self._ros, self.topic, self.msgtype, queue_length=1).subscribe(
            self._on_frame
        )

    def _on_frame(self, msg: dict) -> None:
        with self._cond:
            self._frame = (time.monotonic(), msg)
            self._cond.notify_all()

    def read(self, timeout_s: float = 1.0):
        """The newest frame not served before, as ``(timestamp_s, rgb)``."""
        from sayhi.errors import VideoError

        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._frame is None or self._frame[0] == self._served:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise VideoError(f"camera {self.source!r} gave no frame within {timeout_s} s")
                self._cond.wait(left)
            t, msg = self._frame
            self._served = t
        return t, decode_image_json(msg, self.msgtype, self.source)

    def close(self) -> None:
        _drop(self._ros)


def decode_image_json(msg: dict, msgtype: str, source: str = "camera"):
    """A rosbridge JSON image message (``data`` in base64, as rosbridge sends uint8[]) as RGB."""
    import base64
    from types import SimpleNamespace

    import numpy as np

    from sayhi.errors import VideoError
    from sayhi.features import image_to_rgb

    try:
        data = msg["data"]
        raw = base64.b64decode(data) if isinstance(data, str) else bytes(data)
        fields = {**msg, "data": np.frombuffer(raw, dtype=np.uint8)}
        return image_to_rgb(SimpleNamespace(**fields), msgtype)
    except (KeyError, ValueError, TypeError) as exc:
        raise VideoError(
            f"camera {source!r}: a {msgtype} message could not be decoded ({exc})"
        ) from exc
