"""Routes of a session's event stream (timing decisions, presence, greetings, ...)."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Query, Response

from sayhi.server._api_sessions import CONFLICT, MISSING
from sayhi.server._auth import AnyKey, RobotKey, ServiceDep
from sayhi.server._db import Event
from sayhi.server._paging import Cursor, decode_cursor, send_page
from sayhi.server._schemas import EventBatchIn, EventIn, EventOut

__all__ = ["router"]

router = APIRouter()


@router.post(
    "/sessions/{session_id}/events",
    status_code=201,
    tags=["robot"],
    responses={**MISSING, **CONFLICT},
    response_model=EventOut,
)
def post_event(session_id: uuid.UUID, body: EventIn, service: ServiceDep, _: RobotKey) -> Event:
    """Append an event; a retry with the same ``client_ref`` returns the stored one."""
    return service.add_event(str(session_id), body.type, body.data, body.at, body.client_ref)


@router.post(
    "/sessions/{session_id}/events/batch",
    status_code=201,
    tags=["robot"],
    responses={**MISSING, **CONFLICT},
    response_model=list[EventOut],
)
def post_events(
    session_id: uuid.UUID, body: EventBatchIn, service: ServiceDep, _: RobotKey
) -> list[Event]:
    """Append several events in order, all or none; each as ``POST .../events`` stores one."""
    events = [(e.type, e.data, e.at, e.client_ref) for e in body.events]
    return service.add_events(str(session_id), events)


@router.get(
    "/sessions/{session_id}/events",
    tags=["sessions"],
    responses=MISSING,
    response_model=list[EventOut],
)
def get_events(
    session_id: uuid.UUID,
    response: Response,
    service: ServiceDep,
    _: AnyKey,
    limit: Annotated[int, Query(ge=1, le=1000)] = 500,
    cursor: Cursor = None,
) -> list[Event]:
    """The session's events, in order; ``X-Next-Cursor`` when more follow."""
    (after,) = decode_cursor(cursor, int) or (0,)
    return send_page(response, service.events(str(session_id), after, limit))
