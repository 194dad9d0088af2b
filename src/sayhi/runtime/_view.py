"""The live view as a sink of the loop (``sayhi run --view``): records -> ``sayhi.server.ViewHub``.

For a robot without a back-end: the page (docs/view.md) is served by
``ViewServer(create_view_app(hub, key))`` on 127.0.0.1 by default. Before
consent the hub gets only the station's state; in a session every record
of docs/runtime-events.md, the robot's and the visitor's words as utterances.
"""

from __future__ import annotations

import datetime as dt
import secrets
from collections.abc import Callable
from dataclasses import dataclass

from sayhi._option import option
from sayhi.runtime._machine import Record


@dataclass(frozen=True)
class ViewOptions:
    """Where ``sayhi run --view`` serves the page.

    Parameters
    ----------
    host : str
        127.0.0.1 (this machine only) by default.
    port : int
        0 picks a free port.
    viewer_key : str, optional
        The key that opens the page (at least 16 characters); None: a new one
        is generated and printed.
    """

    host: str = option("127.0.0.1", "With --view: address to listen on.", flag="--view-host")
    port: int = option(8001, "With --view: port (0: a free one).", flag="--view-port")
    viewer_key: str | None = option(
        None,
        "With --view: the page's key (default: generated).",
        envvar="SAYHI_VIEWER_KEY",
        repr=False,
    )


class ViewSink:
    """``Record -> hub``: one station's records onto a :class:`sayhi.server.ViewHub`.

    A record the hub refuses (``ViewEventError``) is not shown; the loop goes
    on and ``notice`` gets one line per session (nothing about the person).
    """

    def __init__(self, hub, station_id: str, notice: Callable[[str], None] = print):
        self.hub, self.station_id, self.notice = hub, station_id, notice
        self._seq: dict[str, int] = {}
        self._refused: set[str] = set()

    def __call__(self, record: Record) -> None:
        from sayhi.server import ViewEventError

        at = record.data.get("at") or dt.datetime.now(dt.UTC).isoformat()
        try:
            if record.type == "state" or record.session_id is not None:
                type_, data = record.type, record.data
                if type_ == "utterance":
                    type_, data = "utterance", self._utterance(record.session_id, data, at)
                self.hub.publish({"type": type_, "station_id": self.station_id,
                                  "session_id": record.session_id, "data": data, "at": at})  # fmt: skip
            if record.type == "session_end":
                self._seq.pop(record.session_id, None)
        except ViewEventError as exc:
            if record.session_id not in self._refused:
                self._refused.add(record.session_id)
                self.notice(f"live view: a {record.type} record not shown ({exc})")

    def _utterance(self, session_id: str, data: dict, at: str) -> dict:
        seq = self._seq.get(session_id, 0) + 1
        self._seq[session_id] = seq
        robot = data.get("speaker") == "robot"
        return {"seq": seq, "speaker": data.get("speaker"), "text": data.get("text", ""),
                "spoken_at": at, "language": data.get("language"),
                "source": "robot" if robot else None, "intent": None, "score": None,
                "latency_ms": None, "reply_to": None}  # fmt: skip


def open_view(station_id: str, options: ViewOptions = ViewOptions(), *,
              notice: Callable[[str], None] = print):  # fmt: skip
    """Start the view's server; return ``(server, sink)`` (``server.stop()`` at the end).

    Raises
    ------
    ConfigError
        If the key is shorter than 16 characters or the port cannot be opened.
    """
    from sayhi.server import ViewHub, ViewServer, create_view_app

    key = options.viewer_key or secrets.token_urlsafe(24)
    hub = ViewHub()
    server = ViewServer(create_view_app(hub, key), host=options.host, port=options.port).start()
    notice(f"live view: {server.url} (viewer key {key})")
    return server, ViewSink(hub, station_id, notice)
