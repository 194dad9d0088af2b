"""Maintenance routes (admin key): statistics, knowledge-base reload, purge, erasure, audit."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Query
from fastapi.responses import JSONResponse

from sayhi.server._api_sessions import MISSING
from sayhi.server._auth import AdminKey, ServiceDep
from sayhi.server._db import AuditEntry
from sayhi.server._kb import KnowledgeBaseError
from sayhi.server._schemas import AuditOut, EraseIn, PurgeIn

__all__ = ["router"]

router = APIRouter(prefix="/admin", tags=["maintenance"])


@router.get("/stats")
def stats(service: ServiceDep, _: AdminKey) -> dict:
    """Counts of sessions, utterances by answer source, events, consents, conditions."""
    return {**service.stats(), "knowledge_base": service.dialogue.kb.name}


@router.post(
    "/kb/reload", responses={422: {"description": "broken file; the old knowledge base stays"}}
)
def reload_kb(service: ServiceDep, _: AdminKey):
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


@router.post("/purge")
def purge(service: ServiceDep, _: AdminKey, body: Annotated[PurgeIn | None, Body()] = None) -> dict:
    """Delete everything older than the retention period (no body: the configured one)."""
    return {"deleted": service.purge(None if body is None else body.retention_days)}


@router.post("/erase", responses=MISSING)
def erase(body: EraseIn, service: ServiceDep, _: AdminKey) -> dict:
    """Erase one session, or every session and consent in a time window."""
    sid = None if body.session_id is None else str(body.session_id)
    return {"deleted": service.erase(sid, body.window())}


@router.get("/audit", response_model=list[AuditOut])
def audit(
    service: ServiceDep, _: AdminKey, limit: Annotated[int, Query(ge=1, le=1000)] = 100
) -> list[AuditEntry]:
    """The latest maintenance actions, newest first."""
    return service.audit_log(limit)
