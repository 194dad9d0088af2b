"""Routes without a key: liveness, readiness, version."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse
from sqlalchemy.exc import SQLAlchemyError

import sayhi
from sayhi.server._auth import ServiceDep

__all__ = ["router"]

router = APIRouter(tags=["maintenance"])


@router.get("/health")
async def health() -> dict:
    """Liveness: the process answers (on the event loop: no worker thread, no database)."""
    return {"status": "ok"}


@router.get("/ready", responses={503: {"description": "not ready"}})
def ready(service: ServiceDep):
    """Readiness: the database answers and a knowledge base is loaded."""
    try:
        service.ping()
    except SQLAlchemyError:
        return JSONResponse({"ready": False, "database": "unreachable"}, status_code=503)
    return {"ready": True, "database": "ok", "knowledge_base": service.dialogue.kb.name}


@router.get("/version")
async def version(request: Request) -> dict:
    """Software version and database schema revision."""
    return {"version": sayhi.__version__, "schema_revision": request.app.state.schema_revision}
