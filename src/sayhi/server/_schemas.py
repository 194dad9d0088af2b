"""Request and response bodies of the API (pydantic); strict limits on every field.

Response models read ORM rows directly (``from_attributes``): a route returns
the row and FastAPI validates it through its ``response_model``.
"""

from __future__ import annotations

import datetime as dt
import math
import uuid
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    model_validator,
)

from sayhi.server._db import as_utc

__all__ = [
    "STATION_PATTERN",
    "AnswerOut",
    "AuditOut",
    "ConsentIn",
    "ConsentOut",
    "EndIn",
    "EndReason",
    "EraseIn",
    "EventIn",
    "EventOut",
    "PresenceIn",
    "PresenceOut",
    "PurgeIn",
    "SessionIn",
    "SessionOut",
    "UtteranceIn",
    "UtteranceOut",
    "UtterancePosted",
]

MAX_TEXT_CHARS = 2000
EndReason = Literal["finished", "user_left", "person_lost", "timeout"]
_EARLIEST = dt.datetime(2000, 1, 1, tzinfo=dt.UTC)
_LATEST = dt.datetime(2200, 1, 1, tzinfo=dt.UTC)


def _no_nul(value: str) -> str:
    # PostgreSQL text cannot hold NUL; refuse it everywhere for one behaviour.
    if "\x00" in value:
        raise ValueError("must not contain NUL characters")
    return value


def _utc(value: dt.datetime) -> dt.datetime:
    if value.tzinfo is None:
        value = value.replace(tzinfo=dt.UTC)
    if not (_EARLIEST <= value <= _LATEST):
        raise ValueError("must be between 2000-01-01 and 2200-01-01")
    return value.astimezone(dt.UTC)


#: Largest magnitude of a number in event data: 2**53, the integers a double (and the
#: view's JavaScript) holds exactly. Beyond it a number is not read back faithfully, and
#: 1e300 or a 400-digit integer broke the replay of its session (issue 20).
MAX_DATA_NUMBER = 2**53


def _json_data(value: dict[str, Any]) -> dict[str, Any]:
    problem = data_problem(value)
    if problem is not None:
        raise ValueError(problem)
    return value


def data_problem(value: Any, path: str = "data") -> str | None:
    """Why ``value`` (free-form JSON) cannot be stored and read back faithfully; None if it can.

    Refused: numbers that are not finite or beyond :data:`MAX_DATA_NUMBER`,
    strings (also keys) with NUL or lone surrogates. The answer names where,
    e.g. ``data.scores.wait``, never the value.
    """
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float):
        finite = isinstance(value, int) or math.isfinite(value)
        if not (finite and -MAX_DATA_NUMBER <= value <= MAX_DATA_NUMBER):
            return f"{path}: numbers must be finite and within ±2**53 (9007199254740992)"
        return None
    if isinstance(value, str):
        return _text_problem(value, path)
    if isinstance(value, list):
        parts = ((f"{path}[{k}]", v) for k, v in enumerate(value))
    elif isinstance(value, dict):
        for key in value:
            if (problem := _text_problem(key, f"{path} (a key)")) is not None:
                return problem
        parts = ((f"{path}.{key[:64]}", v) for key, v in value.items())
    else:
        return f"{path}: must be plain JSON"
    for where, item in parts:
        if (problem := data_problem(item, where)) is not None:
            return problem
    return None


def _text_problem(text: str, path: str) -> str | None:
    if "\x00" in text:
        return f"{path}: must not contain NUL characters"
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return f"{path}: must be valid Unicode (no lone surrogate code points)"
    return None


#: Letters, digits, ``. _ : -``; also the filter of ``GET /sessions`` (no NUL reaches SQL).
STATION_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._:-]*$"
StationId = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=STATION_PATTERN,
        description="Which robot / information point (letters, digits, . _ : -).",
        examples=["bonn-entrance"],
    ),
]
Timestamp = Annotated[dt.datetime, AfterValidator(_utc)]
Text = Annotated[str, Field(min_length=1, max_length=MAX_TEXT_CHARS), AfterValidator(_no_nul)]
Language = Annotated[str, Field(pattern=r"^[a-z]{2,3}(-[A-Za-z]{2,4})?$", max_length=8)]
ClientRef = Annotated[
    str,
    Field(
        min_length=1,
        max_length=64,
        pattern=r"^[A-Za-z0-9._:-]+$",
        description="The robot's own id for this write: a retry with the same client_ref "
        "is answered from the stored row instead of stored twice.",
    ),
]
#: A stored time, aware UTC (SQLite hands back naive ones).
UtcTime = Annotated[dt.datetime, AfterValidator(as_utc)]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)


class _Out(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class ConsentIn(_In):
    """A buzzer press: the visitor agrees to the data-privacy terms."""

    station_id: StationId


class ConsentOut(_Out):
    consent_id: uuid.UUID = Field(validation_alias=AliasChoices("id", "consent_id"))
    station_id: str
    given_at: UtcTime
    expires_at: UtcTime


class PresenceIn(_In):
    """A presence change at a station, as the robot's person detection sees it."""

    station_id: StationId
    present: StrictBool = Field(description="true or false (JSON booleans only).")


class PresenceOut(BaseModel):
    """What the robot should do now.

    ``remind_consent``: someone is there without consent: remind them of the
    data-privacy agreement (nothing about them is stored). ``greet`` /
    ``listen``: the experiment condition of this consented visitor.
    ``decide``: no experiment: let the timing classifier decide. ``idle``:
    nobody there (a consent not yet used for a session ends with the person).
    """

    action: Literal["remind_consent", "greet", "listen", "decide", "idle"]
    consent_id: uuid.UUID | None = None
    condition: Literal["greet_first", "listen_first"] | None = None


class SessionIn(_In):
    station_id: StationId
    #: A session the station opened while the back-end was down (consent ``always``),
    #: with the id and start it gave it; asked again, the stored one is answered (200).
    session_id: uuid.UUID | None = None
    started_at: Timestamp | None = None


class SessionOut(_Out):
    session_id: uuid.UUID = Field(validation_alias=AliasChoices("id", "session_id"))
    station_id: str
    started_at: UtcTime
    ended_at: UtcTime | None
    end_reason: str | None
    condition: str | None
    experiment_seed: int | None
    assignment_index: int | None
    utterances: int = 0
    events: int = 0

    @classmethod
    def of(cls, row: Any, utterances: int = 0, events: int = 0) -> SessionOut:
        """The session ``row`` with its counts of utterances and events."""
        return cls.model_validate(row).model_copy(
            update={"utterances": utterances, "events": events}
        )


class EndIn(_In):
    reason: EndReason


class UtteranceIn(_In):
    """One utterance; a user utterance gets the robot's answer back."""

    speaker: Literal["user", "robot"]
    text: Text
    at: Timestamp | None = Field(None, description="When it was said (default: now).")
    language: Language | None = Field(None, description="ISO code from the ASR, e.g. 'de'.")
    asr_confidence: float | None = Field(None, ge=0.0, le=1.0, allow_inf_nan=False)
    client_ref: ClientRef | None = None


class UtteranceOut(_Out):
    id: int
    seq: int
    speaker: str
    text: str
    spoken_at: UtcTime
    language: str | None
    asr_confidence: float | None
    client_ref: str | None
    source: str | None
    intent: str | None
    score: float | None
    latency_ms: float | None
    reply_to: int | None


class AnswerOut(_Out):
    text: str
    source: Literal["intent", "llm", "fallback"]
    intent: str | None
    score: float
    language: str
    latency_ms: float


class UtterancePosted(_Out):
    utterance: UtteranceOut
    answer: AnswerOut | None = None
    reply: UtteranceOut | None = None


#: Most events in one ``POST /sessions/{id}/events/batch``.
MAX_EVENT_BATCH = 500


class EventIn(_In):
    """A time-stamped event: ``timing_decision``, ``presence``, ``greeting``, ..."""

    type: str = Field(pattern=r"^[a-z][a-z0-9_]{0,31}$", examples=["timing_decision"])
    at: Timestamp | None = None
    data: Annotated[dict[str, Any], AfterValidator(_json_data)] = Field(default_factory=dict)
    client_ref: ClientRef | None = None


class EventBatchIn(_In):
    """Events of one session in the order they happened (a station catching up)."""

    events: list[EventIn] = Field(min_length=1, max_length=MAX_EVENT_BATCH)


class EventOut(_Out):
    id: int
    seq: int
    type: str
    at: UtcTime
    data: dict[str, Any]
    client_ref: str | None = None


class AuditOut(_Out):
    id: int
    at: UtcTime
    actor: str
    action: str
    detail: dict[str, Any]


class PurgeIn(_In):
    retention_days: float | None = Field(
        None, gt=0, le=36500, allow_inf_nan=False, description="Default: the configured one."
    )


class EraseIn(_In):
    """What to erase: one session, or every session and consent in a time window.

    Give ``session_id``; or ``start`` and ``end``; or ``around`` with
    ``minutes`` either side ("I was there around 14:05").
    """

    session_id: uuid.UUID | None = None
    start: Timestamp | None = None
    end: Timestamp | None = None
    around: Timestamp | None = None
    minutes: float = Field(15.0, gt=0, le=24 * 60, allow_inf_nan=False)

    @model_validator(mode="after")
    def _one_target(self):
        targets = [
            self.session_id is not None,
            self.start is not None or self.end is not None,
            self.around is not None,
        ]
        if sum(targets) != 1:
            raise ValueError("give exactly one of: session_id; start and end; around")
        if targets[1] and (self.start is None or self.end is None or self.start > self.end):
            raise ValueError("a window needs both start and end, with start <= end")
        return self

    def window(self) -> tuple[dt.datetime, dt.datetime] | None:
        """The time window to erase (None for a session id)."""
        if self.around is not None:
            delta = dt.timedelta(minutes=self.minutes)
            return self.around - delta, self.around + delta
        if self.start is not None:
            return self.start, self.end
        return None
