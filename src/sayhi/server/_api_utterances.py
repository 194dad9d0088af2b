"""Routes of the dialogue: post an utterance (a user's is answered), read the dialogue."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, Query, Response

from sayhi.server._api_sessions import CONFLICT, MISSING
from sayhi.server._auth import AnyKey, RobotKey, ServiceDep
from sayhi.server._db import Utterance
from sayhi.server._paging import Cursor, decode_cursor, send_page
from sayhi.server._schemas import UtteranceIn, UtteranceOut, UtterancePosted

__all__ = ["BUSY", "router"]

BUSY = {
    503: {
        "description": "every LLM slot is taken (header Retry-After, in seconds); nothing "
        "was stored: send the same request again"
    }
}

router = APIRouter()


@router.post(
    "/sessions/{session_id}/utterances",
    status_code=201,
    tags=["robot"],
    responses={**MISSING, **CONFLICT, **BUSY},
    response_model=UtterancePosted,
)
async def post_utterance(
    session_id: uuid.UUID, body: UtteranceIn, service: ServiceDep, _: RobotKey
) -> dict:
    """Store an utterance; a user utterance is answered (and the answer stored)."""
    utterance, reply, answer = await service.add_utterance(
        str(session_id),
        body.speaker,
        body.text,
        body.at,
        body.language,
        body.asr_confidence,
        body.client_ref,
    )
    return {"utterance": utterance, "reply": reply, "answer": answer}


@router.get(
    "/sessions/{session_id}/utterances",
    tags=["sessions"],
    responses=MISSING,
    response_model=list[UtteranceOut],
)
def get_utterances(
    session_id: uuid.UUID,
    response: Response,
    service: ServiceDep,
    _: AnyKey,
    limit: Annotated[int, Query(ge=1, le=1000)] = 500,
    cursor: Cursor = None,
) -> list[Utterance]:
    """The session's dialogue, in order; ``X-Next-Cursor`` when more follow."""
    (after,) = decode_cursor(cursor, int) or (0,)
    return send_page(response, service.utterances(str(session_id), after, limit))
