"""Routes of the buzzer and the person detection: consent and presence."""

from __future__ import annotations

from fastapi import APIRouter

from sayhi.server._auth import RobotKey, ServiceDep
from sayhi.server._db import Consent
from sayhi.server._schemas import ConsentIn, ConsentOut, PresenceIn, PresenceOut

__all__ = ["router"]

router = APIRouter(tags=["robot"])


@router.post("/consent", status_code=201, response_model=ConsentOut)
def consent(body: ConsentIn, service: ServiceDep, _: RobotKey) -> Consent:
    """The buzzer was pressed at a station: the visitor consents to data collection."""
    return service.give_consent(body.station_id)


@router.post("/presence")
def presence(body: PresenceIn, service: ServiceDep, _: RobotKey) -> PresenceOut:
    """A person appeared or left; the answer says what the robot should do.

    A person leaving (``present`` false) ends a consent not yet used for a
    session: the next person must press the buzzer again.
    """
    action, c = service.presence(body.station_id, body.present)
    return PresenceOut(
        action=action,
        consent_id=None if c is None else c.id,
        condition=None if c is None else c.condition,
    )
