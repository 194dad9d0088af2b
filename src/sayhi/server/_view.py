"""The live view over HTTP: the page, its event stream, the session list and replays.

One router, mounted at ``/view`` by the back-end (:func:`view_router`) and by
the robot's own small server (:func:`create_view_app`, for ``sayhi run
--view`` without a back-end). Every request needs the admin or the viewer key,
in the ``X-API-Key`` header or in the cookie that ``POST /view/login`` sets
(an ``EventSource`` cannot send headers); the robot key is refused. The page
is static (``sayhi/server/view/``) and draws with the vendored uPlot.

The back-end feeds the hub through :class:`ViewedService`: after a write is
stored, the same data goes to the hub, so the page shows nothing the
back-end would not store; ``POST /presence`` only moves the station's state.

No ``from __future__ import annotations``: FastAPI evaluates the endpoint
annotations at definition time.
"""

import asyncio
import datetime as dt
import json
import logging
import threading
import time
import uuid
from importlib import resources
from typing import Annotated, Literal
from urllib.parse import parse_qs

from fastapi import APIRouter, Depends, FastAPI, HTTPException, Query, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import (
    HTMLResponse,
    JSONResponse,
    RedirectResponse,
    Response,
    StreamingResponse,
)
from sqlalchemy import exists, func, select
from sqlalchemy.orm import sessionmaker

from sayhi.errors import ConfigError
from sayhi.server._auth import COOKIE, ViewKeys, backend_keys, view_key, view_role
from sayhi.server._db import READ_ONLY, Event, as_utc
from sayhi.server._db import Session as SessionRow
from sayhi.server._schemas import STATION_PATTERN
from sayhi.server._service import Service
from sayhi.server._viewhub import ViewEventError, ViewHub, replay_timeline, state_after_presence

__all__ = ["ViewKeys", "ViewServer", "ViewedService", "create_view_app", "view_router"]

log = logging.getLogger("sayhi.server.view")
_FIRST_DAY, _LAST_DAY = dt.date(2000, 1, 1), dt.date(2199, 12, 31)  # the stored times' range
_STATIC = {  # name -> media type: the only files served (no paths from the request)
    "view.js": "text/javascript",
    "view.css": "text/css",
    "uPlot.iife.min.js": "text/javascript",
    "uPlot.min.css": "text/css",
}
_SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'self'; script-src 'self'; style-src 'self'; "
    "img-src 'self' data:; connect-src 'self'; frame-ancestors 'none'; form-action 'self'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
    "Cache-Control": "no-store",
}


# --- the back-end's feed ------------------------------------------------------------


class ViewedService(Service):
    """The back-end's :class:`Service`, telling the view's hub what it stored.

    Every override calls the stored operation first and publishes only after
    it succeeded, so the hub holds nothing the database does not. A problem
    in the view is logged and never fails the robot's request.
    """

    def __init__(self, *args, hub: ViewHub | None = None, **kwargs):
        super().__init__(*args, **kwargs)
        self.hub = hub or ViewHub()
        self._stations: dict[str, str] = {}  # session id -> station id
        self._shown: dict[str, set] = {}  # session id -> {(kind, seq)} shown, until it ends
        self._guard = threading.Lock()

    def _publish(self, session_id: str, type_: str, data: dict, at=None) -> None:
        try:
            station = self._stations.get(session_id) or self._station_of(session_id)
            self.hub.publish({"type": type_, "station_id": station, "session_id": session_id,
                              "data": data, "at": at})  # fmt: skip
        except (ViewEventError, LookupError) as exc:
            log.warning("live view: %s event of session %s not shown: %s", type_, session_id, exc)
        except Exception as exc:  # the write is stored: a view problem must not make it a 500
            log.warning("live view: %s event of session %s not shown (%s)", type_, session_id,
                        type(exc).__name__)  # fmt: skip

    def _station_of(self, session_id: str) -> str:
        with self._reader.begin() as db:
            station = db.scalar(select(SessionRow.station_id).where(SessionRow.id == session_id))
        if station is None:
            raise LookupError("unknown session")
        self._stations[session_id] = station
        return station

    def presence(self, station_id, present):
        action, consent = super().presence(station_id, present)
        if self.hub.stations().get(station_id, {}).get("state") != "in_session":
            self.hub.set_state(station_id, state_after_presence(action), known=consent is not None)
        return action, consent

    def start_session(self, station_id, session_id=None, started_at=None):
        session, created = super().start_session(station_id, session_id, started_at)
        self._stations[session.id] = station_id
        if created:
            self._publish(session.id, "session_start", {"condition": session.condition},
                          as_utc(session.started_at))  # fmt: skip
        return session, created

    def end_session(self, session_id, reason):
        session = super().end_session(session_id, reason)
        self._publish(session_id, "session_end", {"reason": reason}, as_utc(session.ended_at))
        with self._guard:
            self._shown.pop(session_id, None)
            self._stations.pop(session_id, None)
        return session

    def _fresh(self, session_id: str, kind: str, row_id: int) -> bool:
        # A retried (idempotent) write answers with the stored row: show it once.
        # By row id, not seq: an utterance that arrives late takes its place by time.
        with self._guard:
            seen = self._shown.setdefault(session_id, set())
            if (kind, row_id) in seen:
                return False
            seen.add((kind, row_id))
            return True

    def add_events(self, session_id, events):
        stored = super().add_events(session_id, events)  # add_event comes here too
        for event in stored:
            if self._fresh(session_id, "event", event.id):
                self._publish(session_id, event.type, event.data, as_utc(event.at))
        return stored

    async def add_utterance(self, session_id, *args, **kwargs):
        utterance, reply, answer = await super().add_utterance(session_id, *args, **kwargs)
        for u in (utterance, reply):
            if u is not None and self._fresh(session_id, "utterance", u.id):
                self._publish(session_id, "utterance", utterance_dict(u), as_utc(u.spoken_at))
        return utterance, reply, answer

    def _forget_gone(self) -> None:
        held = self.hub.sessions()
        if not held:
            return
        with self._reader.begin() as db:
            alive = set(db.scalars(select(SessionRow.id).where(SessionRow.id.in_(held))))
        self.hub.forget([s for s in held if s not in alive])

    def purge(self, *args, **kwargs):
        counts = super().purge(*args, **kwargs)
        self._forget_gone()
        return counts

    def erase(self, *args, **kwargs):
        counts = super().erase(*args, **kwargs)
        self._forget_gone()
        return counts


def utterance_dict(u) -> dict:
    """An utterance row as the view shows it (the back-end's stored fields)."""
    return {
        "id": u.id,
        "seq": u.seq,
        "speaker": u.speaker,
        "text": u.text,
        "spoken_at": as_utc(u.spoken_at).isoformat(),
        "language": u.language,
        "source": u.source,
        "intent": u.intent,
        "score": u.score,
        "latency_ms": u.latency_ms,
        "reply_to": u.reply_to,
    }


# --- stored sessions ------------------------------------------------------------------


def list_sessions(service: Service, filters: dict, limit: int, offset: int) -> dict:
    """One page of sessions, newest first, with the total and who opened each."""
    conditions = []
    if filters.get("station_id"):
        conditions.append(SessionRow.station_id == filters["station_id"])
    if filters.get("date"):
        day = dt.datetime.combine(filters["date"], dt.time(), tzinfo=dt.UTC)
        conditions.append(SessionRow.started_at >= day)
        conditions.append(SessionRow.started_at < day + dt.timedelta(days=1))
    condition = filters.get("condition")
    if condition == "none":
        conditions.append(SessionRow.condition.is_(None))
    elif condition:
        conditions.append(SessionRow.condition == condition)
    if filters.get("opener"):
        conditions.append(
            exists().where(
                Event.session_id == SessionRow.id,
                Event.type == "greeting",
                Event.data["opener"].as_string() == filters["opener"],
            )
        )
    reader = sessionmaker(service.engine.execution_options(**{READ_ONLY: True}))
    with reader.begin() as db:
        total = db.scalar(select(func.count()).select_from(SessionRow).where(*conditions))
        rows = list(
            db.scalars(
                select(SessionRow)
                .where(*conditions)
                .order_by(SessionRow.started_at.desc(), SessionRow.id)
                .limit(limit)
                .offset(offset)
            )
        )
        greetings = db.execute(
            select(Event.session_id, Event.data)
            .where(Event.session_id.in_([r.id for r in rows]), Event.type == "greeting")
            .order_by(Event.seq.desc())
        ).all()
        counts = dict(
            db.execute(
                select(Event.session_id, func.count())
                .where(Event.session_id.in_([r.id for r in rows]))
                .group_by(Event.session_id)
            ).all()
        )
        opener = {sid: data.get("opener") for sid, data in greetings}  # first greeting wins
        listed = [
            {**session_dict(r), "opener": opener.get(r.id), "events": counts.get(r.id, 0)}
            for r in rows
        ]
    return {"total": total, "limit": limit, "offset": offset, "sessions": listed}


def session_dict(s) -> dict:
    """A session row as the view shows it."""
    ended = as_utc(s.ended_at)
    return {
        "session_id": s.id,
        "station_id": s.station_id,
        "started_at": as_utc(s.started_at).isoformat(),
        "ended_at": None if ended is None else ended.isoformat(),
        "end_reason": s.end_reason,
        "condition": s.condition,
    }


def _every_row(read_page, session_id: str) -> list:
    """Every row of a session's paged list (``Service.events`` or ``.utterances``), in order."""
    rows, after = [], 0
    while True:
        page = read_page(session_id, after=after)
        rows.extend(page.rows)
        if page.next_key is None:
            return rows
        (after,) = page.next_key


def session_replay(service: Service, session_id: str) -> dict:
    """A stored session and its timeline (:func:`replay_timeline`)."""
    session, _, _ = service.get_session(session_id)
    events = [
        {"seq": e.seq, "type": e.type, "at": as_utc(e.at).isoformat(), "data": e.data}
        for e in _every_row(service.events, session_id)
    ]
    utterances = [utterance_dict(u) for u in _every_row(service.utterances, session_id)]
    info = session_dict(session)
    return {"session": info, "timeline": replay_timeline(info, events, utterances)}


# --- the router -----------------------------------------------------------------------


def _page(name: str) -> str:
    return resources.files("sayhi.server").joinpath("view", name).read_text(encoding="utf-8")


def _html(body: str, code: int = 200) -> HTMLResponse:
    return HTMLResponse(body, status_code=code, headers=_SECURITY_HEADERS)


def _login_page(message: str = "", code: int = 401) -> HTMLResponse:
    text = _page("login.html").replace("{message}", message)
    return _html(text, code)


def _sse(kind: str, items) -> bytes:
    return f"event: {kind}\ndata: {json.dumps(items, separators=(',', ':'))}\n\n".encode()


def view_router(
    hub: ViewHub,
    keys: ViewKeys,
    service: Service | None = None,
    push_interval_s: float = 0.1,
) -> APIRouter:
    """The live view's routes under ``/view``.

    Parameters
    ----------
    hub : ViewHub
        What the page shows live.
    keys : ViewKeys
        Who may see it.
    service : Service, optional
        The back-end's store, for the session list and replays (None: live only).
    push_interval_s : float
        How often the event stream sends what changed (0.1 s: up to 10 updates a second).
    """
    router = APIRouter(prefix="/view", tags=["view"])
    viewer = Annotated[str, Depends(view_key(keys))]
    _login_routes(router, keys)
    _live_routes(router, hub, viewer, sessions=service is not None, push_interval_s=push_interval_s)
    if service is not None:
        _stored_routes(router, service, viewer)
    return router


def _login_routes(router: APIRouter, keys: ViewKeys) -> None:
    """The page (or the login form), logging in and out."""

    @router.get("", response_class=HTMLResponse, include_in_schema=False)
    def page(request: Request):
        """The page (the login form without a valid key)."""
        try:
            role = view_role(keys, request)
        except HTTPException as exc:
            return _login_page(exc.detail, exc.status_code)
        if role is None:
            return _login_page()
        return _html(_page("index.html"))

    @router.post("/login", include_in_schema=False)
    async def login(request: Request):
        """Check the key from the login form; set the login cookie (a new random token)."""
        form = parse_qs((await request.body()).decode("utf-8", "replace"))
        key = (form.get("key") or [""])[0].strip()
        try:
            role = keys.role(key)
        except HTTPException as exc:
            return _login_page(exc.detail, exc.status_code)
        if role is None:
            return _login_page("That key does not open the view.")
        response = RedirectResponse("/view", status.HTTP_303_SEE_OTHER)
        response.set_cookie(COOKIE, keys.login(role), max_age=int(keys.login_ttl_s), path="/view",
                            httponly=True, samesite="strict")  # fmt: skip
        return response

    @router.post("/logout", include_in_schema=False)
    def logout(request: Request):
        keys.logout(request.cookies.get(COOKIE))  # the old cookie no longer opens anything
        response = RedirectResponse("/view", status.HTTP_303_SEE_OTHER)
        response.delete_cookie(COOKIE, path="/view")
        return response


def _live_routes(router: APIRouter, hub: ViewHub, viewer, sessions: bool,
                 push_interval_s: float) -> None:  # fmt: skip
    """The page's files, what the view offers, and the live event stream."""
    Viewer = viewer

    @router.get("/static/{name}", include_in_schema=False)
    def static(name: str, _: Viewer):
        if name not in _STATIC:
            raise HTTPException(status.HTTP_404_NOT_FOUND, "no such file")
        body = resources.files("sayhi.server").joinpath("view", name).read_bytes()
        return Response(body, media_type=_STATIC[name], headers=_SECURITY_HEADERS)

    @router.get("/api/config")
    def config(role: Viewer) -> dict:
        """What this view offers: ``sessions`` (stored sessions and replays) or live only."""
        return {"role": role, "sessions": sessions, "window_s": hub.options.window_s}

    @router.get("/stream", include_in_schema=False)  # text/event-stream, never ends
    async def stream(request: Request, _: Viewer):
        """Server-sent events: ``snapshot`` (all items shown now), then ``items`` as they come."""
        headers = {**_SECURITY_HEADERS, "X-Accel-Buffering": "no"}
        return StreamingResponse(_events(hub, request, push_interval_s),
                                 media_type="text/event-stream", headers=headers)  # fmt: skip


async def _events(hub: ViewHub, request: Request, push_interval_s: float):
    """The event stream's messages, until the hub closes or the client goes."""
    seq, items = hub.snapshot()
    yield _sse("snapshot", items)
    quiet_since = time.monotonic()
    while not (hub.closed or await request.is_disconnected()):
        await asyncio.sleep(push_interval_s)
        new = hub.since(seq)
        if new is None:  # fell behind the backlog: start over
            seq, items = hub.snapshot()
            yield _sse("snapshot", items)
        elif new:
            seq = new[-1]["seq"]
            yield _sse("items", new)
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since > 15:
            yield b": keep-alive\n\n"
            quiet_since = time.monotonic()


def _stored_routes(router: APIRouter, service: Service, viewer) -> None:
    """The back-end's stored sessions and their replays."""
    Viewer = viewer

    @router.get("/api/sessions")
    def sessions(
        _: Viewer,
        station_id: Annotated[str | None, Query(max_length=64, pattern=STATION_PATTERN)] = None,
        date: dt.date | None = None,
        condition: Literal["greet_first", "listen_first", "none"] | None = None,
        opener: Literal["robot", "user"] | None = None,
        limit: Annotated[int, Query(ge=1, le=200)] = 20,
        offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    ) -> dict:
        """Stored sessions, newest first, filtered; ``total`` counts every match."""
        if date is not None and not (_FIRST_DAY <= date <= _LAST_DAY):
            # 9999-12-31 + 1 day overflowed: a 500 (issue 20)
            problem = {"loc": ("query", "date"), "type": "value_error",
                       "msg": f"must be between {_FIRST_DAY} and {_LAST_DAY}"}  # fmt: skip
            raise RequestValidationError([problem])
        filters = {"station_id": station_id, "date": date, "condition": condition,
                   "opener": opener}  # fmt: skip
        return list_sessions(service, filters, limit, offset)

    @router.get("/api/sessions/{session_id}/replay")
    def replay(session_id: uuid.UUID, _: Viewer) -> dict:
        """A stored session's timeline: decisions, scores, presence, greeting, utterances."""
        return session_replay(service, str(session_id))


def attach_view(app: FastAPI, service: ViewedService, config) -> None:
    """Mount the live view on the back-end's app (``/view``)."""
    app.state.view_hub = service.hub
    app.include_router(view_router(service.hub, backend_keys(config), service))


# --- the robot's own small server -------------------------------------------------------


def create_view_app(hub: ViewHub, viewer_key: str, push_interval_s: float = 0.1) -> FastAPI:
    """A server with the live view only, for a robot without a back-end.

    The loop calls ``hub.publish(event)`` (and ``hub.set_state`` before
    consent); the page at ``/view`` shows it. There are no stored sessions.

    Parameters
    ----------
    hub : ViewHub
    viewer_key : str
        The key that opens the page (at least 16 characters).
    push_interval_s : float

    Raises
    ------
    ConfigError
        If the key is shorter than 16 characters.
    """
    app = FastAPI(title="sayhi live view", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.view_hub = hub
    app.include_router(view_router(hub, ViewKeys({"viewer": viewer_key}), None, push_interval_s))

    @app.get("/", include_in_schema=False)
    def root():
        return RedirectResponse("/view")

    @app.exception_handler(HTTPException)
    async def _http(_request, exc: HTTPException):
        return JSONResponse({"detail": exc.detail}, exc.status_code, headers=exc.headers)

    return app


class ViewServer:
    """Run an app (the view alone, or the back-end) under uvicorn on a thread.

    Examples
    --------
    >>> hub = ViewHub()                                           # doctest: +SKIP
    >>> with ViewServer(create_view_app(hub, key), port=0) as server:  # doctest: +SKIP
    ...     print(server.url)                                     # http://127.0.0.1:PORT/view
    ...     hub.publish(event)                                    # the loop, at 10 fps

    Parameters
    ----------
    app : FastAPI
    host : str
        127.0.0.1 by default (this machine only).
    port : int
        0 picks a free port.
    """

    def __init__(self, app: FastAPI, host: str = "127.0.0.1", port: int = 0):
        import uvicorn

        # An open page keeps its event stream open: do not wait for it on shutdown.
        self._config = uvicorn.Config(app, host=host, port=port, log_level="warning",
                                      access_log=False, lifespan="on",
                                      timeout_graceful_shutdown=1)  # fmt: skip
        self.app = app
        self._server = uvicorn.Server(self._config)
        self._thread = threading.Thread(target=self._server.run, name="sayhi-view", daemon=True)
        self.host = host
        self.port = port

    @property
    def base(self) -> str:
        """``http://HOST:PORT``."""
        return f"http://{self.host}:{self.port}"

    @property
    def url(self) -> str:
        """The page's address."""
        return f"{self.base}/view"

    def start(self) -> "ViewServer":
        """Start serving; returns once the port is open."""
        self._thread.start()
        deadline = time.monotonic() + 30
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                raise ConfigError(f"the view server could not listen on {self.host}:{self.port}")
            time.sleep(0.02)
        self.port = self._server.servers[0].sockets[0].getsockname()[1]
        return self

    def stop(self) -> None:
        """Stop serving (ending open event streams first) and wait for the thread."""
        hub = getattr(self.app.state, "view_hub", None)
        if hub is not None:
            hub.close()
        self._server.should_exit = True
        self._thread.join(timeout=10)

    def __enter__(self) -> "ViewServer":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
