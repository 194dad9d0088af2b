"""Routes of the station's settings: recording (admin sets, robot reads) and the tablet token."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from sayhi.server._auth import AdminKey, RobotKey, ServiceDep
from sayhi.server._db import StationRecording
from sayhi.server._schemas import (
    STATION_PATTERN,
    RecordingIn,
    RecordingOut,
    StationRecordingOut,
    TabletTokenOut,
)

__all__ = ["StationPath", "router"]

router = APIRouter()

#: A station id in a path, checked as in bodies.
StationPath = Annotated[str, Path(min_length=1, max_length=64, pattern=STATION_PATTERN)]


@router.put("/admin/recording", tags=["maintenance"])
def set_recording(body: RecordingIn, service: ServiceDep, _: AdminKey) -> RecordingOut:
    """Set what a station records, from its next session on (audited)."""
    row = service.set_recording(body.station_id, body.video, body.audio)
    return RecordingOut.model_validate(row)


@router.get("/admin/recording", tags=["maintenance"], response_model=list[RecordingOut])
def list_recording(service: ServiceDep, _: AdminKey) -> list[StationRecording]:
    """Every station's recording setting (a station not listed records nothing)."""
    return service.recordings()


@router.get("/stations/{station_id}/recording", tags=["robot"])
def station_recording(
    station_id: StationPath, service: ServiceDep, _: RobotKey
) -> StationRecordingOut:
    """What this station records in a session starting now (asked at each session start)."""
    video, audio = service.recording_of(station_id)
    return StationRecordingOut(video=video, audio=audio)


@router.post("/admin/stations/{station_id}/tablet-token", tags=["maintenance"])
def new_tablet_token(station_id: StationPath, service: ServiceDep, _: AdminKey) -> TabletTokenOut:
    """A new token for the station's visitor tablet; the old one stops working (audited)."""
    return TabletTokenOut(token=service.new_tablet_token(station_id))
