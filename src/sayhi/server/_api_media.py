"""Routes of the station's recordings: upload (robot key), list and download (admin key).

An upload's body is streamed to a temporary file (the edge middleware lets
it through unread, :func:`~sayhi.server._media.is_media_upload`), counted
against ``ServerConfig.media_max_bytes`` and hashed on the way, then renamed
into place while the session row is locked. Whether the session may have a
recording of that kind is checked before the first byte is read and again
before the file is placed.
"""

from __future__ import annotations

import asyncio
import hashlib
import os
import uuid
from typing import Annotated

import anyio.to_thread
from fastapi import APIRouter, Path, Request
from fastapi.responses import FileResponse
from starlette.requests import ClientDisconnect

from sayhi.server._api_sessions import CONFLICT, MISSING
from sayhi.server._auth import AdminKey, RobotKey, ServiceDep
from sayhi.server._db import MediaFile
from sayhi.server._media import CONTENT_TYPES, NAME_PATTERN, MediaRefused, media_kind
from sayhi.server._schemas import MediaOut

__all__ = ["router"]

router = APIRouter()

#: Bytes gathered before one write to disk (in a worker thread).
_WRITE_BYTES = 1 << 20

MediaName = Annotated[str, Path(max_length=48, pattern=NAME_PATTERN, examples=["camera-0.mp4"])]
_UPLOAD_DOC = {
    "requestBody": {
        "required": True,
        "content": {t: {"schema": {"type": "string", "format": "binary"}} for t in CONTENT_TYPES},
    }
}
_REFUSALS = {
    **MISSING,
    **CONFLICT,
    408: {"description": "no byte of the body for --body-timeout seconds"},
    413: {"description": "larger than media_max_bytes"},
    415: {
        "description": "Content-Type not one of video/mp4, audio/mp4, audio/wav, video/x-matroska"
    },
}


@router.put(
    "/sessions/{session_id}/media/{name}",
    status_code=201,
    tags=["robot"],
    responses=_REFUSALS,
    openapi_extra=_UPLOAD_DOC,
)
async def put_media(
    session_id: uuid.UUID, name: MediaName, request: Request, service: ServiceDep, _: RobotKey
) -> MediaOut:
    """Store a recording of the session (raw body); the same name again replaces it.

    409 without consent, or when recording this kind (video for video files,
    audio for audio files) was off at the station when the session started.
    """
    sid = str(session_id)
    kind, content_type = media_kind(name, request.headers.get("content-type"))
    await anyio.to_thread.run_sync(service.check_media, sid, kind)
    upload = await _receive(request, service)
    try:
        row = await anyio.to_thread.run_sync(
            service.store_media, sid, name, content_type, kind, upload
        )
    finally:
        upload["path"].unlink(missing_ok=True)  # placed: gone already; refused: removed
    return MediaOut.model_validate(row)


async def _receive(request: Request, service) -> dict:
    """Stream the body into a fresh temporary file: its ``path``, ``bytes`` and ``sha256``."""
    limit = service.config.media_max_bytes
    declared = request.headers.get("content-length")
    if declared is not None and (not declared.isdigit() or int(declared) > limit):
        raise MediaRefused(413, f"recording larger than {limit} bytes (media_max_bytes)")
    fd, tmp = service.media.new_upload()
    digest, size, pending = hashlib.sha256(), 0, bytearray()
    try:
        with os.fdopen(fd, "wb") as fh:
            async for chunk in _chunks(request, service.config.body_timeout_s):
                size += len(chunk)
                if size > limit:
                    raise MediaRefused(
                        413, f"recording larger than {limit} bytes (media_max_bytes)"
                    )
                pending += chunk
                if len(pending) >= _WRITE_BYTES:
                    await anyio.to_thread.run_sync(_write, fh, digest, bytes(pending), False)
                    pending.clear()
            await anyio.to_thread.run_sync(_write, fh, digest, bytes(pending), True)
        if size == 0:
            raise MediaRefused(422, "the recording is empty (send the file as the request body)")
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return {"path": tmp, "bytes": size, "sha256": digest.hexdigest()}


async def _chunks(request: Request, idle_s: float):
    """The body's chunks; 408 when none arrives for ``idle_s`` seconds."""
    stream = request.stream().__aiter__()
    while True:
        try:
            async with asyncio.timeout(idle_s):
                chunk = await anext(stream)
        except StopAsyncIteration:
            return
        except TimeoutError:
            raise MediaRefused(408, f"no byte of the recording for {idle_s:g} s") from None
        except ClientDisconnect:
            raise MediaRefused(400, "the client went away during the upload") from None
        if chunk:
            yield chunk


def _write(fh, digest, data: bytes, last: bool) -> None:
    # In a worker thread: hashing and writing release the GIL for large buffers.
    digest.update(data)
    fh.write(data)
    if last:
        fh.flush()
        os.fsync(fh.fileno())  # on disk before the 201


@router.get(
    "/admin/sessions/{session_id}/media",
    tags=["maintenance"],
    response_model=list[MediaOut],
    responses=MISSING,
)
def list_media(session_id: uuid.UUID, service: ServiceDep, _: AdminKey) -> list[MediaFile]:
    """The session's recordings: name, size, SHA-256, content type."""
    return service.media_files(str(session_id))


@router.get(
    "/admin/sessions/{session_id}/media/{name}",
    tags=["maintenance"],
    response_class=FileResponse,
    responses={
        **MISSING,
        200: {"content": {t: {} for t in CONTENT_TYPES}},
        410: {"description": "listed, but its file is gone from the media folder"},
    },
)
def get_media(session_id: uuid.UUID, name: MediaName, service: ServiceDep, _: AdminKey):
    """Download one recording (streamed from disk); 410 when its file was removed from the
    media folder by hand (the row is kept: the list still says what was stored)."""
    row, path = service.media_file(str(session_id), name)
    if not path.is_file():
        raise MediaRefused(410, f"recording '{name}' of session '{session_id}' is listed but "
                           "its file is missing from the media folder (removed outside the "
                           "server)")  # fmt: skip
    return FileResponse(path, media_type=row.content_type, filename=row.name,
                        headers={"X-Content-SHA256": row.sha256})  # fmt: skip
