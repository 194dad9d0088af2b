"""The live view's memory: what each station shows now, and a session's replay timeline.

Pure: no I/O. :class:`ViewHub` is fed by the back-end (after each stored
write) or directly by the live loop (``sayhi run --view``), and read by the
page's event stream. It keeps, per station, the station's state (idle,
waiting for consent, person present, in session) and the current session's
items: the last 30 s of timing decisions, commits, the greeting, the
transcript, the latest latency. Before consent it keeps the station's state
and nothing else: an item about a person needs an open session, and a
session needs consent. Everything is in memory; nothing is written.
Stations that never had a consent or a session are bounded in number and
time (:class:`ViewHubOptions`), so new station ids cannot grow the memory
or the snapshot every page gets on connecting.

:func:`replay_timeline` turns a stored session (its events and utterances)
into the arrays the page draws, on the loop's session clock ``t``.
"""

from __future__ import annotations

import datetime as dt
import statistics
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from sayhi.errors import SayhiError

__all__ = [
    "STATION_STATES",
    "ViewEventError",
    "ViewHub",
    "ViewHubOptions",
    "replay_timeline",
    "state_after_presence",
]

#: The station states the view shows, in the order of an interaction.
STATION_STATES = ("idle", "waiting_consent", "present", "in_session")
# the live loop's station states the view shows as one of its own (departing: the
# session is over and nobody is asked; docs/runtime-events.md)
LOOP_STATES = {"departing": "idle"}

# Items that describe the person or the dialogue: only inside an open session.
_SESSION_TYPES = frozenset(
    {"timing_decision", "commit", "greeting", "heard", "latency", "presence", "utterance",
     "session_end"}
)  # fmt: skip
_KEPT_ONE = frozenset({"latency", "presence"})  # only the latest is kept live


class ViewEventError(SayhiError, ValueError):
    """An event the view cannot take (malformed, or about a person outside a session)."""


@dataclass(frozen=True)
class ViewHubOptions:
    """How much the live view keeps.

    Parameters
    ----------
    window_s : float
        Timing decisions kept per station, in seconds of session time (the chart).
    max_items : int
        Other items kept per station's current session (commits, utterances, ...).
    backlog : int
        Items kept for connected pages that fall behind; beyond it they resync.
    max_unknown_stations : int
        Stations kept that never had a consent or a session (only a presence
        state); beyond, the one not heard of longest is forgotten.
    unknown_station_ttl_s : float
        Such a station is forgotten once not heard of for so long.
    """

    window_s: float = 30.0
    max_items: int = 500
    backlog: int = 5000
    max_unknown_stations: int = 100
    unknown_station_ttl_s: float = 600.0

    def __post_init__(self):
        ok = self.max_unknown_stations >= 1 and self.unknown_station_ttl_s > 0
        if not (ok and self.window_s > 0 and self.max_items >= 1 and self.backlog >= 1):
            raise ViewEventError(f"invalid view options: {self}")


def state_after_presence(action: str) -> str:
    """The station state that the back-end's answer to ``POST /presence`` implies.

    ``remind_consent`` (someone there, no consent) is ``waiting_consent``;
    ``idle`` is ``idle``; ``greet`` / ``listen`` / ``decide`` (a consented
    person) is ``present``.
    """
    if action == "remind_consent":
        return "waiting_consent"
    if action == "idle":
        return "idle"
    return "present"


@dataclass
class _Station:
    state: str = "idle"
    state_seq: int = 0
    since: str = ""
    session_id: str | None = None
    decisions: deque = field(default_factory=deque)  # items of timing_decision
    items: deque = field(default_factory=deque)  # other session items
    latest: dict = field(default_factory=dict)  # type -> item, for _KEPT_ONE
    known: bool = False  # had a consent or a session: never forgotten
    heard: float = 0.0  # time.monotonic() of the last change


class ViewHub:
    """Thread-safe, in-memory state of every station, and the stream of changes.

    Each change is an *item* ``{seq, station_id, session_id, type, at, data}``
    with a strictly increasing ``seq``. A page first takes :meth:`snapshot`
    and then :meth:`since` its last ``seq``.

    Parameters
    ----------
    options : ViewHubOptions

    Examples
    --------
    >>> hub = ViewHub()
    >>> hub.set_state("bonn-1", "waiting_consent")
    >>> hub.publish({"type": "timing_decision", "station_id": "bonn-1", "session_id": "s1",
    ...              "data": {"frame": 0, "t": 0.0, "action": "wait",
    ...                       "scores": {"wait": 0.8, "speak": 0.1, "listen": 0.1}}})
    >>> hub.stations()["bonn-1"]["state"]
    'in_session'
    """

    def __init__(self, options: ViewHubOptions = ViewHubOptions()):
        self.options = options
        self._lock = threading.Lock()
        self._seq = 0
        self._stations: dict[str, _Station] = {}
        self._sessions: dict[str, str] = {}  # session id -> station id
        self._ended: deque = deque(maxlen=1000)  # recently ended sessions: never reopened
        self._log: deque = deque()
        self._evicted = 0  # highest seq that fell out of the backlog
        self.closed = False  # set by close(): open event streams end

    # --- writing --------------------------------------------------------------------

    def set_state(
        self, station_id: str, state: str, at: str | None = None, known: bool = False
    ) -> None:
        """Set a station's state (the only thing kept about a station before consent).

        ``known``: the station has a consent. Stations that never had one nor
        a session are bounded (``max_unknown_stations``, ``unknown_station_ttl_s``).
        """
        if state not in STATION_STATES:
            raise ViewEventError(f"station state must be one of {STATION_STATES}, got {state!r}")
        with self._lock:
            self._set_state(self._station(station_id, known), station_id, state, at)

    def publish(self, event: dict[str, Any]) -> None:
        """Take one event of the live loop (docs/runtime-events.md) or one utterance.

        Parameters
        ----------
        event : dict
            ``{type, station_id, session_id, data, at?}``: ``type`` as in the
            event contract, or ``utterance`` (data as the back-end stores an
            utterance), or ``session_start`` (data ``{condition}``). A
            ``state`` event needs no session; every other type needs the
            ``session_id`` of the consented session it belongs to. The first
            item of a new session at a station replaces the previous
            session's items there; ``session_end`` closes it.

        Raises
        ------
        ViewEventError
            If the event is not a dict with a string ``type``, a ``station_id``
            and a dict ``data``, or is about a person without a ``session_id``.
        """
        type_, station_id, session_id, data, at = _fields(event)
        if type_ == "state":
            self.set_state(station_id, data["state"], at)
            return
        if session_id is None:
            raise ViewEventError(
                f"a {type_!r} event needs the session_id of a consented session; "
                "before consent only the station state is shown"
            )
        with self._lock:
            station = self._station(station_id)
            if station.session_id != session_id:
                if session_id in self._ended:
                    raise ViewEventError(f"session {session_id!r} has ended")
                if self._sessions.get(session_id, station_id) != station_id:
                    raise ViewEventError(f"session {session_id!r} belongs to another station")
                self._open(station, station_id, session_id, at)
            item = self._item(station_id, session_id, type_, at, data)
            if type_ == "timing_decision":
                station.decisions.append(item)
                self._trim(station)
            elif type_ in _KEPT_ONE:
                station.latest[type_] = item
            else:
                station.items.append(item)
                while len(station.items) > self.options.max_items:
                    station.items.popleft()
            if type_ == "session_end":
                if session_id not in self._ended:
                    self._ended.append(session_id)
                self._set_state(station, station_id, "idle", at)

    def forget(self, session_ids) -> list[str]:
        """Drop everything about these sessions (after an erasure or purge).

        Returns
        -------
        list of str
            The session ids that were known and are now forgotten.
        """
        gone = []
        with self._lock:
            for sid in session_ids:
                station_id = self._sessions.pop(sid, None)
                if station_id is None:
                    continue
                gone.append(sid)
                station = self._stations[station_id]
                if station.session_id == sid:
                    station.session_id = None
                    station.decisions.clear()
                    station.items.clear()
                    station.latest.clear()
                kept = [i for i in self._log if i.get("session_id") != sid]
                self._log.clear()
                self._log.extend(kept)
                self._item(station_id, sid, "forget", None, {})
        return gone

    def close(self) -> None:
        """End the event streams of open pages (the server is stopping)."""
        self.closed = True

    def sessions(self) -> list[str]:
        """The session ids the hub holds items of."""
        with self._lock:
            return list(self._sessions)

    # --- reading --------------------------------------------------------------------

    def snapshot(self) -> tuple[int, list[dict]]:
        """Everything shown now, as items in ``seq`` order, and the current ``seq``."""
        with self._lock:
            items = []
            for station_id, st in self._stations.items():
                items.append(self._state_item(station_id, st))
                items.extend(st.items)
                items.extend(st.decisions)
                items.extend(st.latest.values())
            items.sort(key=lambda i: i["seq"])
            return self._seq, items

    def since(self, seq: int) -> list[dict] | None:
        """Items after ``seq``; None when some of them are no longer kept (resync)."""
        with self._lock:
            if seq < self._evicted:
                return None
            return [i for i in self._log if i["seq"] > seq] if seq < self._seq else []

    def stations(self) -> dict[str, dict]:
        """Each station's state, since when, and its current session id."""
        with self._lock:
            return {
                sid: {"state": st.state, "since": st.since, "session_id": st.session_id}
                for sid, st in self._stations.items()
            }

    # --- internals (lock held) --------------------------------------------------------

    def _station(self, station_id: str, known: bool = False) -> _Station:
        now = time.monotonic()
        station = self._stations.get(station_id)
        if station is None:
            self._forget_unknown(now)
            station = self._stations[station_id] = _Station()
        station.known = station.known or known
        station.heard = now
        return station

    def _forget_unknown(self, now: float) -> None:
        # 2,000 presence calls with new station ids were all kept (a 673 KB snapshot).
        unknown = sorted((st.heard, sid) for sid, st in self._stations.items() if not st.known)
        too_old = now - self.options.unknown_station_ttl_s
        over = len(unknown) - self.options.max_unknown_stations + 1
        for k, (heard, sid) in enumerate(unknown):
            if heard < too_old or k < over:
                del self._stations[sid]

    def _item(self, station_id, session_id, type_, at, data) -> dict:
        self._seq += 1
        item = {"seq": self._seq, "station_id": station_id, "session_id": session_id,
                "type": type_, "at": at or _now(), "data": data}  # fmt: skip
        self._log.append(item)
        if len(self._log) > self.options.backlog:
            self._evicted = self._log.popleft()["seq"]
        return item

    def _state_item(self, station_id: str, st: _Station) -> dict:
        return {"seq": st.state_seq, "station_id": station_id, "session_id": st.session_id,
                "type": "state", "at": st.since, "data": {"state": st.state}}  # fmt: skip

    def _set_state(self, st: _Station, station_id: str, state: str, at: str | None) -> None:
        if state == st.state and st.state_seq:
            return
        st.state = state
        item = self._item(station_id, st.session_id, "state", at, {"state": state})
        st.state_seq, st.since = item["seq"], item["at"]

    def _open(self, st: _Station, station_id: str, session_id: str, at: str | None) -> None:
        if st.session_id is not None:
            self._sessions.pop(st.session_id, None)
        st.session_id = session_id
        st.known = True
        st.decisions.clear()
        st.items.clear()
        st.latest.clear()
        self._sessions[session_id] = station_id
        self._set_state(st, station_id, "in_session", at)

    def _trim(self, st: _Station) -> None:
        last = _t(st.decisions[-1])
        if last is None:
            limit = int(self.options.window_s * 10)
            while len(st.decisions) > limit:
                st.decisions.popleft()
            return
        while len(st.decisions) > 1:
            first = _t(st.decisions[0])  # a decision without t goes first
            if first is not None and first >= last - self.options.window_s:
                break
            st.decisions.popleft()


def _fields(event) -> tuple[str, str, str | None, dict, str | None]:
    if not isinstance(event, dict):
        raise ViewEventError(f"an event must be a dict, got {type(event).__name__}")
    type_, station_id = event.get("type"), event.get("station_id")
    data, session_id, at = event.get("data", {}), event.get("session_id"), event.get("at")
    if not isinstance(type_, str) or not type_:
        raise ViewEventError("an event needs a string 'type'")
    if not isinstance(station_id, str) or not station_id:
        raise ViewEventError(f"a {type_!r} event needs a string 'station_id'")
    if not isinstance(data, dict):
        raise ViewEventError(f"the 'data' of a {type_!r} event must be a dict")
    if session_id is not None and not isinstance(session_id, str):
        raise ViewEventError(f"the 'session_id' of a {type_!r} event must be a string")
    if isinstance(at, dt.datetime):
        at = at.astimezone(dt.UTC).isoformat()
    elif at is not None and not isinstance(at, str):
        raise ViewEventError(f"the 'at' of a {type_!r} event must be an ISO time")
    if type_ == "state":
        state = LOOP_STATES.get(data.get("state"), data.get("state"))
        if state not in STATION_STATES:
            raise ViewEventError(f"a state event needs data.state in {STATION_STATES} "
                                 f"(or the loop's {tuple(LOOP_STATES)})")  # fmt: skip
        data = {**data, "state": state}
    return type_, station_id, session_id, data, at


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat()


#: Largest session time ``t`` (s) the view places on its clock; beyond, an item goes by
#: its wall clock (a stored ``t`` of 1e300 made every replay of its session a 500).
MAX_T_S = 10.0**9


def _number(value, bound: float = 2.0**53) -> float | None:
    """``value`` as a float if it is a finite JSON number within ``bound``, else None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if isinstance(value, int) and abs(value) > bound:
        return None  # float() of a 400-digit integer raises OverflowError
    number = float(value)
    return number if abs(number) <= bound else None  # inf and nan fail this too


def _t(item: dict) -> float | None:
    return _number(item["data"].get("t"), MAX_T_S)


# --- replay ---------------------------------------------------------------------------


def _wall(value) -> dt.datetime:
    if isinstance(value, str):
        value = dt.datetime.fromisoformat(value)
    return value if value.tzinfo else value.replace(tzinfo=dt.UTC)


def _unusable_numbers(events: list[dict]) -> int:
    """How many stored ``t`` and scores the replay cannot use (not finite, out of range)."""
    count = 0
    for e in events:
        d = e["data"]
        count += d.get("t") is not None and _t(e) is None
        scores = d.get("scores") if isinstance(d.get("scores"), dict) else {}
        count += sum(scores.get(k) is not None and _number(scores.get(k)) is None
                     for k in ("wait", "speak", "listen"))  # fmt: skip
    return count


def replay_timeline(session: dict, events: list[dict], utterances: list[dict]) -> dict:
    """A stored session as the page's replay draws it, on the loop's clock ``t``.

    Events carry the loop's session time ``data.t``; utterances only a wall
    clock. The wall clock of ``t = 0`` is the median of ``at - t`` over the
    events that have both (so a robot whose session started a little before
    the back-end's lines up); without any, the session's ``started_at``.

    Parameters
    ----------
    session : dict
        ``started_at`` (and optionally ``ended_at``, ``end_reason``, ...).
    events : list of dict
        ``{seq, type, at, data}`` in order, as ``GET /sessions/{id}/events``.
    utterances : list of dict
        As ``GET /sessions/{id}/utterances`` (``spoken_at``, ``speaker``, ``text``,
        ``source``, ...).

    Returns
    -------
    dict
        ``decisions`` (parallel lists ``t``, ``wait``, ``speak``, ``listen``,
        ``action``, ``forecasted``, ``pose2d``), ``commits``, ``greeting``
        (or None), ``presence``, ``states``, ``latency``, ``utterances``
        (each with ``t``), ``end`` (or None), ``duration``, ``notices`` (what
        could not be used, e.g. a stored ``t`` of 1e300: placed by its wall clock).
    """
    offsets = [
        (_wall(e["at"]) - dt.timedelta(seconds=_t(e))).timestamp()
        for e in events
        if _t(e) is not None
    ]
    zero = statistics.median(offsets) if offsets else _wall(session["started_at"]).timestamp()

    def t_of(item: dict, wall_key: str = "at") -> float:
        t = _t(item) if "data" in item else None
        return round(t if t is not None else _wall(item[wall_key]).timestamp() - zero, 3)

    decisions, out = _events_on_timeline(events, t_of)
    out["utterances"] = _utterances_on_timeline(utterances, t_of)
    out["decisions"] = decisions
    skipped = _unusable_numbers(events)
    out["notices"] = [f"{skipped} stored numbers (t or scores) are not finite numbers in range "
                      "and are left out"] if skipped else []  # fmt: skip
    times = decisions["t"] + [i["t"] for i in out["utterances"]] + [c["t"] for c in out["commits"]]
    if out["end"]:
        times.append(out["end"]["t"])
    out["duration"] = max(times, default=0.0)
    return out


def _events_on_timeline(events: list[dict], t_of) -> tuple[dict, dict]:
    """The replay's decisions (parallel lists) and its commits, greeting, presence,
    states, latency and end, from the stored events in order."""
    decisions = {k: [] for k in ("t", "wait", "speak", "listen", "action", "forecasted", "pose2d")}
    out = {"commits": [], "greeting": None, "presence": [], "states": [], "latency": [],
           "end": None}  # fmt: skip
    for e in sorted(events, key=lambda e: e.get("seq", 0)):
        d, t = e["data"], t_of(e)
        if e["type"] == "timing_decision":
            scores = d.get("scores") if isinstance(d.get("scores"), dict) else {}
            decisions["t"].append(t)
            for k in ("wait", "speak", "listen"):
                v = scores.get(k)
                decisions[k].append(_number(v))
            decisions["action"].append(d.get("action"))
            decisions["forecasted"].append(bool(d.get("forecasted", False)))
            decisions["pose2d"].append(d.get("pose2d"))
        elif e["type"] == "commit":
            out["commits"].append({"t": t, "action": d.get("action"), "frame": d.get("frame")})
        elif e["type"] == "greeting" and out["greeting"] is None:
            out["greeting"] = {"t": t, **{k: d.get(k) for k in ("text", "type", "language",
                                                               "opener")}}  # fmt: skip
        elif e["type"] == "presence":
            out["presence"].append({"t": t, "present": bool(d.get("present"))})
        elif e["type"] == "state":
            out["states"].append({"t": t, "state": d.get("state")})
        elif e["type"] == "latency":
            out["latency"].append({"t": t, "stages": d.get("stages", {})})
        elif e["type"] == "session_end":
            out["end"] = {"t": t, "reason": d.get("reason")}
    return decisions, out


def _utterances_on_timeline(utterances: list[dict], t_of) -> list[dict]:
    """The utterances in order, each with its ``t``; an answer never before its question."""
    keys = ("seq", "speaker", "text", "source", "intent", "score", "latency_ms", "language")
    out, said = [], {}
    for u in sorted(utterances, key=lambda u: u.get("seq", 0)):
        # An answer is stamped by the server's clock, its question by the robot's:
        # never show an answer before its question.
        t = max(t_of(u, "spoken_at"), said.get(u.get("reply_to"), float("-inf")))
        said[u.get("id")] = t
        out.append({"t": t, **{k: u.get(k) for k in keys}})
    return out
