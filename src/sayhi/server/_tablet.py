"""The visitor's tablet: a page showing the station's current dialogue, and its data.

The operator opens ``/tablet/STATION#token=TOKEN`` once on the tablet under
the robot's head (the token from ``POST /admin/stations/STATION/tablet-token``);
the visitor types nothing. The page asks ``/tablet/STATION/dialogue`` every
0.5 s with the token in the ``X-Tablet-Token`` header (or ``?token=``) and
draws the current session's utterances, large; with no session running it
shows only a greeting. A token opens its own station's dialogue only (403 for
another's); a replaced token is 401. The page is static (``view/tablet.*``),
fills text with ``textContent`` only, and is served with the live view's
security headers (no referrer: the token in the address stays on the tablet).
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Header, HTTPException, Query, status
from fastapi.responses import HTMLResponse, JSONResponse, Response

from sayhi.server._api_station import StationPath
from sayhi.server._auth import ServiceDep
from sayhi.server._view import _SECURITY_HEADERS, _page

__all__ = ["router"]

router = APIRouter(prefix="/tablet", tags=["tablet"])

_FILES = {"tablet.js": "text/javascript", "tablet.css": "text/css"}  # the only files served


def _tablet_station(
    station_id: StationPath,
    service: ServiceDep,
    header: Annotated[str | None, Header(alias="X-Tablet-Token", max_length=200)] = None,
    token: Annotated[str | None, Query(max_length=200)] = None,
) -> str:
    """The station the token opens: 401 without a valid one, 403 for another station's."""
    given = header or token
    holder = service.tablet_station(given) if given else None
    if holder is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing or outdated tablet token (X-Tablet-Token header or ?token=; "
            "POST /admin/stations/{station_id}/tablet-token makes one)",
        )
    if holder != station_id:
        raise HTTPException(status.HTTP_403_FORBIDDEN, "this tablet token is another station's")
    return station_id


TabletStation = Annotated[str, Depends(_tablet_station)]


@router.get("/_/{name}", include_in_schema=False)
def static(name: str):
    """The page's script and style sheet."""
    if name not in _FILES:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such file")
    return Response(_page(name), media_type=_FILES[name], headers=_SECURITY_HEADERS)


@router.get("/{station_id}", response_class=HTMLResponse, include_in_schema=False)
def page(station_id: StationPath):
    """The tablet's page (holds no data: it asks ``/dialogue`` with the token)."""
    return HTMLResponse(_page("tablet.html"), headers=_SECURITY_HEADERS)


@router.get("/{station_id}/dialogue", responses={401: {}, 403: {}})
def dialogue(station: TabletStation, service: ServiceDep):
    """The station's current session's utterances in order (empty without a running session).

    ``{"active": bool, "language": "de" | "en" | null, "utterances": [{seq,
    speaker, text, language}]}``: the last 40 utterances of the session now
    running at the station; nothing before consent, between sessions or
    after the session ended.
    """
    return JSONResponse(service.tablet_dialogue(station), headers={"Cache-Control": "no-store"})
