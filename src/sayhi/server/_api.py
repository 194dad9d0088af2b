"""The HTTP API (FastAPI): authentication, limits, error translation, routes.

Robot endpoints need the robot key, maintenance the admin key, both in the
``X-API-Key`` header, compared in constant time. Errors are JSON
``{"detail": ...}`` without stack traces or SQL.

No ``from __future__ import annotations`` here: FastAPI must evaluate the
endpoint annotations at definition time, as they name local dependencies.
"""

import asyncio
import datetime as dt
import hmac
import logging
import uuid
from contextlib import asynccontextmanager
from typing import Annotated, Literal

from fastapi import Depends, FastAPI, HTTPException, Query, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.security import APIKeyHeader
from sqlalchemy.exc import SQLAlchemyError

import sayhi
from sayhi.server._config import ServerConfig
from sayhi.server._db import as_utc, create_db_engine, migrate
from sayhi.server._kb import KnowledgeBaseError
from sayhi.server._llm import OllamaClient
from sayhi.server._manager import DialogueManager, shipped_knowledge_base
from sayhi.server._schemas import (
    STATION_PATTERN,
    AnswerOut,
    ConsentIn,
    ConsentOut,
    EndIn,
    EraseIn,
    EventIn,
    EventOut,
    PresenceIn,
    PresenceOut,
    PurgeIn,
    SessionIn,
    SessionOut,
    UtteranceIn,
    UtteranceOut,
    UtterancePosted,
)
from sayhi.server._service import ConflictError, NotFoundError, Service
from sayhi.server._view import ViewedService, attach_view

__all__ = ["create_app"]

log = logging.getLogger("sayhi.server")
_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="robot or admin key")


class _BodyLimit:
    """ASGI middleware: refuse bodies over ``limit`` bytes (413) or not UTF-8 (400)."""

    def __init__(self, app, limit: int):
        self.app = app
        self.limit = limit

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.limit):
            return await self._refuse(send)
        body, more = b"", True
        while more:
            message = await receive()
            if message["type"] != "http.request":
                return await self.app(scope, receive, send)  # client went away
            body += message.get("body", b"")
            more = message.get("more_body", False)
            if len(body) > self.limit:
                return await self._refuse(send)
        try:
            body.decode("utf-8")
        except UnicodeDecodeError as exc:
            return await self._refuse(
                send, 400, f"request body is not valid UTF-8 (byte {exc.start}); send UTF-8 JSON"
            )
        sent = False

        async def replay():
            nonlocal sent
            if sent:
                return await receive()
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self.app(scope, replay, send)

    async def _refuse(self, send, code: int = 413, detail: str | None = None):
        detail = detail or f"request body larger than {self.limit} bytes"
        response = JSONResponse({"detail": detail}, status_code=code)
        await response({"type": "http"}, None, send)


def create_app(config: ServerConfig) -> FastAPI:
    """Build the FastAPI application for ``config``.

    The database is migrated and the knowledge base loaded here, so a broken
    set-up fails before the server accepts a request.

    Parameters
    ----------
    config : ServerConfig

    Returns
    -------
    FastAPI
        The app; ``app.state.service`` is its :class:`Service`.

    Raises
    ------
    ConfigError
        If the database cannot be reached or migrated, or the knowledge base is broken.
    """
    engine = create_db_engine(config.database_url)
    try:
        revision = migrate(engine)
        dialogue = DialogueManager(
            config.knowledge_base or shipped_knowledge_base(),
            OllamaClient(config.llm) if config.llm is not None else None,
            config.prompt,
            config.max_sentences,
            config.history_turns,
        )
    except Exception:
        engine.dispose()
        raise
    service = ViewedService(engine, config, dialogue)  # a Service that also feeds /view

    @asynccontextmanager
    async def lifespan(_app):
        purger = None
        if config.purge_every_h > 0:
            purger = asyncio.create_task(_purge_periodically(service, config.purge_every_h * 3600))
        yield
        if purger is not None:
            purger.cancel()
        if service.dialogue.llm is not None:
            service.dialogue.llm.close()
        service.engine.dispose()

    app = FastAPI(
        title="sayhi back-end",
        version=sayhi.__version__,
        description=(
            "Interaction sessions, consent, dialogue and persistence for the robot of "
            "'When to Say Hi'. Robot endpoints need the robot key, maintenance the admin "
            "key, in the X-API-Key header."
        ),
        lifespan=lifespan,
    )
    app.state.service = service
    attach_view(app, service, config)
    app.add_middleware(_BodyLimit, limit=config.max_body_bytes)

    def _check(key: str | None, *allowed: str) -> str:
        given = (key or "").encode()
        # compare_digest against every key (no early exit), so timing says nothing.
        roles = {
            "robot": hmac.compare_digest(given, config.robot_key.encode()),
            "admin": hmac.compare_digest(given, config.admin_key.encode()),
        }
        for role in allowed:
            if roles[role]:
                return role
        if any(roles.values()):
            raise HTTPException(status.HTTP_403_FORBIDDEN, "this key may not use this endpoint")
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing or wrong API key (send it in the X-API-Key header)",
            headers={"WWW-Authenticate": "ApiKey"},
        )

    def robot(key: Annotated[str | None, Depends(_key_header)]) -> str:
        return _check(key, "robot")

    def admin(key: Annotated[str | None, Depends(_key_header)]) -> str:
        return _check(key, "admin")

    def anyone(key: Annotated[str | None, Depends(_key_header)]) -> str:
        return _check(key, "robot", "admin")

    @app.exception_handler(NotFoundError)
    async def _not_found(_request: Request, exc: NotFoundError):
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(ConflictError)
    async def _conflict(_request: Request, exc: ConflictError):
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, exc: RequestValidationError):
        # FastAPI's documented shape (loc, msg, type), without echoing the input back.
        problems = [
            {"loc": list(err.get("loc", ())), "msg": err.get("msg", "invalid"), "type": err["type"]}
            for err in exc.errors()
        ]
        return JSONResponse({"detail": problems}, status_code=422)

    @app.exception_handler(SQLAlchemyError)
    async def _database(_request: Request, exc: SQLAlchemyError):
        log.error("database error: %s", exc.__class__.__name__, exc_info=exc)
        return JSONResponse(
            {"detail": "the database is unavailable or refused the write; try again"},
            status_code=503,
        )

    @app.exception_handler(Exception)
    async def _internal(_request: Request, exc: Exception):
        ref = uuid.uuid4().hex[:12]
        log.error("internal error %s", ref, exc_info=exc)
        return JSONResponse({"detail": f"internal server error (logged as {ref})"}, 500)

    # --- open --------------------------------------------------------------------------

    @app.get("/health", tags=["maintenance"])
    def health() -> dict:
        """Liveness: the process answers."""
        return {"status": "ok"}

    @app.get("/ready", tags=["maintenance"], responses={503: {"description": "not ready"}})
    def ready():
        """Readiness: the database answers and a knowledge base is loaded."""
        try:
            service.ping()
        except SQLAlchemyError:
            return JSONResponse({"ready": False, "database": "unreachable"}, status_code=503)
        return {"ready": True, "database": "ok", "knowledge_base": service.dialogue.kb.name}

    @app.get("/version", tags=["maintenance"])
    def version() -> dict:
        """Software version and database schema revision."""
        return {"version": sayhi.__version__, "schema_revision": revision}

    # --- robot -------------------------------------------------------------------------

    @app.post("/consent", status_code=201, tags=["robot"])
    def consent(body: ConsentIn, _: Annotated[str, Depends(robot)]) -> ConsentOut:
        """The buzzer was pressed at a station: the visitor consents to data collection."""
        c = service.give_consent(body.station_id)
        return ConsentOut(
            consent_id=c.id, station_id=c.station_id, given_at=c.given_at, expires_at=c.expires_at
        )

    @app.post("/presence", tags=["robot"])
    def presence(body: PresenceIn, _: Annotated[str, Depends(robot)]) -> PresenceOut:
        """A person appeared or left; the answer says what the robot should do."""
        action, c = service.presence(body.station_id, body.present)
        return PresenceOut(
            action=action,
            consent_id=None if c is None else c.id,
            condition=None if c is None else c.condition,
        )

    def _session_out(s, n_utt: int = 0, n_ev: int = 0) -> SessionOut:
        return SessionOut(
            session_id=s.id,
            station_id=s.station_id,
            started_at=as_utc(s.started_at),
            ended_at=as_utc(s.ended_at),
            end_reason=s.end_reason,
            condition=s.condition,
            experiment_seed=s.experiment_seed,
            assignment_index=s.assignment_index,
            utterances=n_utt,
            events=n_ev,
        )

    conflict = {409: {"description": "conflict with the current state"}}
    missing = {404: {"description": "unknown session"}}

    @app.post("/sessions", status_code=201, tags=["robot"], responses=conflict)
    def start_session(body: SessionIn, _: Annotated[str, Depends(robot)]) -> SessionOut:
        """Start a session; needs the station's consent (409 without it)."""
        return _session_out(service.start_session(body.station_id))

    @app.get("/sessions", tags=["maintenance"])
    def list_sessions(
        _: Annotated[str, Depends(admin)],
        station_id: Annotated[str | None, Query(max_length=64, pattern=STATION_PATTERN)] = None,
        state: Annotated[Literal["active", "ended"] | None, Query(alias="status")] = None,
        end_reason: Literal["finished", "user_left", "person_lost", "timeout"] | None = None,
        started_after: dt.datetime | None = None,
        started_before: dt.datetime | None = None,
        limit: Annotated[int, Query(ge=1, le=500)] = 100,
        offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    ) -> list[SessionOut]:
        """Sessions matching the filters, newest first."""
        rows = service.list_sessions(
            station_id,
            state,
            end_reason,
            _bound(started_after),
            _bound(started_before),
            limit,
            offset,
        )
        return [_session_out(s) for s in rows]

    @app.get("/sessions/{session_id}", tags=["sessions"], responses=missing)
    def get_session(session_id: uuid.UUID, _: Annotated[str, Depends(anyone)]) -> SessionOut:
        """One session with its counts of utterances and events."""
        return _session_out(*service.get_session(str(session_id)))

    @app.post("/sessions/{session_id}/end", tags=["robot"], responses={**missing, **conflict})
    def end_session(
        session_id: uuid.UUID, body: EndIn, _: Annotated[str, Depends(robot)]
    ) -> SessionOut:
        """End a session with its reason (409 if it already ended)."""
        service.end_session(str(session_id), body.reason)
        return _session_out(*service.get_session(str(session_id)))  # with its counts

    def _utt_out(u) -> UtteranceOut:
        return UtteranceOut(
            id=u.id,
            seq=u.seq,
            speaker=u.speaker,
            text=u.text,
            spoken_at=as_utc(u.spoken_at),
            language=u.language,
            asr_confidence=u.asr_confidence,
            client_ref=u.client_ref,
            source=u.source,
            intent=u.intent,
            score=u.score,
            latency_ms=u.latency_ms,
            reply_to=u.reply_to,
        )

    @app.post(
        "/sessions/{session_id}/utterances",
        status_code=201,
        tags=["robot"],
        responses={**missing, **conflict},
    )
    def post_utterance(
        session_id: uuid.UUID, body: UtteranceIn, _: Annotated[str, Depends(robot)]
    ) -> UtterancePosted:
        """Store an utterance; a user utterance is answered (and the answer stored)."""
        utt, reply, answer = service.add_utterance(
            str(session_id),
            body.speaker,
            body.text,
            body.at,
            body.language,
            body.asr_confidence,
            body.client_ref,
        )
        return UtterancePosted(
            utterance=_utt_out(utt),
            reply=None if reply is None else _utt_out(reply),
            answer=None
            if answer is None
            else AnswerOut(
                text=answer.text,
                source=answer.source,
                intent=answer.intent,
                score=answer.score,
                language=answer.language,
                latency_ms=answer.latency_ms,
            ),  # fmt: skip
        )

    @app.get("/sessions/{session_id}/utterances", tags=["sessions"], responses=missing)
    def get_utterances(
        session_id: uuid.UUID, _: Annotated[str, Depends(anyone)]
    ) -> list[UtteranceOut]:
        """The session's dialogue, in order."""
        return [_utt_out(u) for u in service.utterances(str(session_id))]

    @app.post(
        "/sessions/{session_id}/events",
        status_code=201,
        tags=["robot"],
        responses={**missing, **conflict},
    )
    def post_event(
        session_id: uuid.UUID, body: EventIn, _: Annotated[str, Depends(robot)]
    ) -> EventOut:
        """Append an event (timing decision, presence change, greeting chosen...)."""
        e = service.add_event(str(session_id), body.type, body.data, body.at)
        return EventOut(id=e.id, seq=e.seq, type=e.type, at=as_utc(e.at), data=e.data)

    @app.get("/sessions/{session_id}/events", tags=["sessions"], responses=missing)
    def get_events(session_id: uuid.UUID, _: Annotated[str, Depends(anyone)]) -> list[EventOut]:
        """The session's events, in order."""
        return [
            EventOut(id=e.id, seq=e.seq, type=e.type, at=as_utc(e.at), data=e.data)
            for e in service.events(str(session_id))
        ]

    # --- admin -------------------------------------------------------------------------

    @app.get("/admin/stats", tags=["maintenance"])
    def stats(_: Annotated[str, Depends(admin)]) -> dict:
        """Counts of sessions, utterances by answer source, events, consents, conditions."""
        return {**service.stats(), "knowledge_base": service.dialogue.kb.name}

    @app.post(
        "/admin/kb/reload",
        tags=["maintenance"],
        responses={422: {"description": "broken file; the old knowledge base stays"}},
    )
    def reload_kb(_: Annotated[str, Depends(admin)]):
        """Re-read the knowledge base; a broken file leaves the old one in force."""
        try:
            kb = service.dialogue.reload()
        except KnowledgeBaseError as exc:
            service.audit("kb_reload_failed", {"error": str(exc)})
            return JSONResponse(
                {"detail": str(exc), "in_force": service.dialogue.kb.name}, status_code=422
            )
        service.audit("kb_reload", {"name": kb.name, "intents": len(kb.intents)})
        return {"name": kb.name, "intents": len(kb.intents), "languages": list(kb.languages)}

    @app.post("/admin/purge", tags=["maintenance"])
    def purge(body: PurgeIn, _: Annotated[str, Depends(admin)]) -> dict:
        """Delete everything older than the retention period."""
        return {"deleted": service.purge(body.retention_days)}

    @app.post("/admin/erase", tags=["maintenance"], responses=missing)
    def erase(body: EraseIn, _: Annotated[str, Depends(admin)]) -> dict:
        """Erase one session, or every session and consent in a time window."""
        sid = None if body.session_id is None else str(body.session_id)
        return {"deleted": service.erase(sid, body.window())}

    @app.get("/admin/audit", tags=["maintenance"])
    def audit(
        _: Annotated[str, Depends(admin)], limit: Annotated[int, Query(ge=1, le=1000)] = 100
    ) -> list[dict]:
        """The latest maintenance actions, newest first."""
        return [
            {
                "id": a.id,
                "at": as_utc(a.at),
                "actor": a.actor,
                "action": a.action,
                "detail": a.detail,
            }
            for a in service.audit_log(limit)
        ]

    return app


async def _purge_periodically(service: Service, every_s: float) -> None:
    # Retention is enforced even if nobody calls /admin/purge: at start, then periodically.
    while True:
        try:
            await asyncio.to_thread(service.purge, None, "system")
        except Exception:  # a database hiccup must not end the loop
            log.exception("scheduled purge failed; retrying in %.0f s", every_s)
        await asyncio.sleep(every_s)


def _bound(value: dt.datetime | None) -> dt.datetime | None:
    # Query times without a zone are UTC; out-of-range ones are clamped, not errors.
    if value is None:
        return None
    value = as_utc(value)
    low, high = dt.datetime(1970, 1, 2, tzinfo=dt.UTC), dt.datetime(9999, 1, 1, tzinfo=dt.UTC)
    try:
        return min(max(value.astimezone(dt.UTC), low), high)
    except OverflowError:
        return low if value.year < 5000 else high
