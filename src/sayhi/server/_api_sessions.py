"""Routes of sessions: start, end, read one, list (admin)."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Literal

from fastapi import APIRouter, Query, Response

from sayhi.server._auth import AdminKey, AnyKey, RobotKey, ServiceDep
from sayhi.server._db import Session, as_utc
from sayhi.server._paging import Cursor, decode_cursor, send_page
from sayhi.server._schemas import STATION_PATTERN, EndIn, EndReason, SessionIn, SessionOut

__all__ = ["CONFLICT", "MISSING", "router"]

CONFLICT = {409: {"description": "conflict with the current state"}}
MISSING = {404: {"description": "unknown session"}}

router = APIRouter()


@router.post("/sessions", status_code=201, tags=["robot"], responses=CONFLICT)
def start_session(
    body: SessionIn, response: Response, service: ServiceDep, _: RobotKey
) -> SessionOut:
    """Start a session; needs the station's consent (409 without it).

    With ``session_id`` (and ``started_at``): the session a station opened while the
    back-end was down; 200 with the stored one if it exists already.
    """
    sid = str(body.session_id) if body.session_id else None
    session, created = service.start_session(body.station_id, sid, body.started_at)
    if not created:
        response.status_code = 200
    return SessionOut.of(session)


@router.get("/sessions", tags=["maintenance"], response_model=list[SessionOut])
def list_sessions(
    response: Response,
    service: ServiceDep,
    _: AdminKey,
    station_id: Annotated[str | None, Query(max_length=64, pattern=STATION_PATTERN)] = None,
    state: Annotated[Literal["active", "ended"] | None, Query(alias="status")] = None,
    end_reason: EndReason | None = None,
    started_after: dt.datetime | None = None,
    started_before: dt.datetime | None = None,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=1_000_000)] = 0,
    cursor: Cursor = None,
) -> list[Session]:
    """Sessions matching the filters, newest first; ``X-Next-Cursor`` when more follow."""
    page = service.list_sessions(
        station_id,
        state,
        end_reason,
        _bound(started_after),
        _bound(started_before),
        limit,
        offset,
        decode_cursor(cursor, dt.datetime, uuid.UUID),
    )
    return send_page(response, page)


@router.get("/sessions/{session_id}", tags=["sessions"], responses=MISSING)
def get_session(session_id: uuid.UUID, service: ServiceDep, _: AnyKey) -> SessionOut:
    """One session with its counts of utterances and events."""
    return SessionOut.of(*service.get_session(str(session_id)))


@router.post("/sessions/{session_id}/end", tags=["robot"], responses={**MISSING, **CONFLICT})
def end_session(session_id: uuid.UUID, body: EndIn, service: ServiceDep, _: RobotKey) -> SessionOut:
    """End a session with its reason (409 if it already ended)."""
    service.end_session(str(session_id), body.reason)
    return SessionOut.of(*service.get_session(str(session_id)))  # with its counts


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
