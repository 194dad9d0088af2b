"""The HTTP API (FastAPI): the app, its edge limits, error translation and routers.

Routes live in one ``APIRouter`` module per resource (``_api_maintenance``,
``_api_presence``, ``_api_sessions``, ``_api_utterances``, ``_api_events``,
``_api_admin``) and name the key roles they admit through the aliases of
``_auth``. Errors are JSON ``{"detail": ...}`` without stack traces, SQL or
personal text (also in the log: ``_logsafe``).

The live view (``_view``) is mounted after them with its own key check
(admin or the read-only viewer key); its :class:`ViewedService` is the
app's service and feeds the view only what was stored.
"""

from __future__ import annotations

import asyncio
import logging
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import DataError, SQLAlchemyError

import sayhi
from sayhi.errors import ConfigError
from sayhi.server import _logsafe
from sayhi.server._api_admin import router as admin_router
from sayhi.server._api_events import router as events_router
from sayhi.server._api_maintenance import router as maintenance_router
from sayhi.server._api_media import router as media_router
from sayhi.server._api_presence import router as presence_router
from sayhi.server._api_sessions import router as sessions_router
from sayhi.server._api_station import router as station_router
from sayhi.server._api_utterances import router as utterances_router
from sayhi.server._config import ServerConfig
from sayhi.server._db import create_db_engine, migrate
from sayhi.server._edge import RequestGuard, internal_error
from sayhi.server._llm import OllamaClient
from sayhi.server._manager import DialogueManager, LLMBusy, shipped_knowledge_base
from sayhi.server._media import MediaRefused, is_media_upload
from sayhi.server._service import ConflictError, NotFoundError, Service
from sayhi.server._tablet import router as tablet_router
from sayhi.server._view import ViewedService, attach_view

__all__ = ["ROUTERS", "create_app"]

log = logging.getLogger("sayhi.server")

#: Seconds a client is told to wait after a database failure (503).
DATABASE_RETRY_AFTER_S = 2

#: Every router of the API, in the order of the OpenAPI document.
ROUTERS = (
    maintenance_router,
    presence_router,
    sessions_router,
    utterances_router,
    events_router,
    media_router,
    station_router,
    admin_router,
    tablet_router,
)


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
    _logsafe.install()
    engine = create_db_engine(config.database_url)
    try:
        revision = migrate(engine)
        dialogue = DialogueManager(
            config.knowledge_base or shipped_knowledge_base(),
            OllamaClient(config.llm) if config.llm is not None else None,
            config.prompt,
            config.max_sentences,
            config.history_turns,
            config.llm_max_concurrent,
            config.match_max_concurrent,
            config.match_max_pending,
        )
    except Exception:
        engine.dispose()
        raise
    service = ViewedService(engine, config, dialogue)  # a Service that also feeds /view
    try:
        service.media.prepare()
    except OSError as exc:
        engine.dispose()
        raise ConfigError(f"cannot use media folder '{service.media.root}': {exc}") from exc
    app = FastAPI(
        title="sayhi back-end",
        version=sayhi.__version__,
        description=(
            "Interaction sessions, consent, dialogue and persistence for the robot of "
            "'When to Say Hi'. Robot endpoints need the robot key, maintenance the admin "
            "key, in the X-API-Key header."
        ),
        lifespan=_lifespan,
    )
    app.state.service = service
    app.state.schema_revision = revision
    app.add_middleware(
        RequestGuard,
        max_bytes=config.max_body_bytes,
        max_depth=config.max_json_depth,
        timeout_s=config.body_timeout_s,
        streamed=is_media_upload,  # recordings: streamed to disk by their route
    )
    _add_error_handlers(app)
    for router in ROUTERS:
        app.include_router(router)
    attach_view(app, service, config)
    return app


@asynccontextmanager
async def _lifespan(app: FastAPI):
    service: Service = app.state.service
    anyio.to_thread.current_default_thread_limiter().total_tokens = service.config.worker_threads
    purger = None
    if service.config.purge_every_h > 0:
        purger = asyncio.create_task(_purge_periodically(service, service.config.purge_every_h))
    yield
    if purger is not None:
        purger.cancel()
    if service.dialogue.llm is not None:
        await service.dialogue.llm.aclose()
    service.engine.dispose()


def _add_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(NotFoundError)
    async def _not_found(_request: Request, exc: NotFoundError):
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(ConflictError)
    async def _conflict(_request: Request, exc: ConflictError):
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(MediaRefused)
    async def _media_refused(_request: Request, exc: MediaRefused):
        # 408 and 413 leave unread bytes on the connection: close it.
        headers = {"Connection": "close"} if exc.status in (408, 413) else None
        detail = str(exc)
        if exc.status == 422:  # the documented shape of a 422
            detail = [{"loc": ["path", "name"], "msg": detail, "type": "media_refused"}]
        return JSONResponse({"detail": detail}, status_code=exc.status, headers=headers)

    @app.exception_handler(LLMBusy)
    async def _busy(_request: Request, exc: LLMBusy):
        return JSONResponse(
            {"detail": str(exc)},
            status_code=503,
            headers={"Retry-After": str(exc.retry_after_s)},
        )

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
        # Class names only: the message can quote what a visitor said.
        orig = getattr(exc, "orig", None)
        cause = "" if orig is None else f" ({type(orig).__module__}.{type(orig).__name__})"
        log.error("database error: %s%s", type(exc).__name__, cause)
        if isinstance(exc, DataError):  # this value can never be stored: a retry cannot help
            problem = {"loc": ["body"], "msg": "the database refused a value of this request",
                       "type": "database_refused_value"}  # fmt: skip
            return JSONResponse({"detail": [problem]}, status_code=422)
        return JSONResponse(
            {"detail": "the database is unavailable or refused the write; try again"},
            status_code=503,
            headers={"Retry-After": str(DATABASE_RETRY_AFTER_S)},
        )

    @app.exception_handler(Exception)
    async def _internal(_request: Request, exc: Exception):
        return internal_error(exc)  # the edge answers the routes' errors; this, its own


async def _purge_periodically(service: Service, every_h: float) -> None:
    # Retention is enforced even if nobody calls /admin/purge: at start, then periodically.
    while True:
        try:
            await anyio.to_thread.run_sync(service.purge, None, "system")
        except Exception:  # a database hiccup must not end the loop
            log.exception("scheduled purge failed; retrying in %.0f h", every_h)
        await asyncio.sleep(every_h * 3600)
