"""Sessions: the service's part for ``_api_sessions``, and what the other parts share.

:class:`SessionOps` is a part of :class:`~sayhi.server._service.Service`
(one of its bases): every method is one transaction over the service's
database (``self._tx``, ``self._read``), blocking (run in the worker
threads). A session starts on the consent of :class:`PresenceOps`; the
session lock (:meth:`SessionOps._locked_session`), the per-session sequence
numbers (:func:`next_seq`) and the pages of rows (:class:`Page`) are used by
the utterances, events and recordings too.
"""

from __future__ import annotations

import datetime as dt
import uuid
from dataclasses import dataclass

from sqlalchemy import and_, func, or_, select
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import Event, Session, Utterance, as_utc, utcnow
from sayhi.server._errors import ConflictError, NotFoundError
from sayhi.server._presence import end_open_consents
from sayhi.server._station import recording_setting

__all__ = ["Page", "SessionOps", "check_active", "next_seq", "page_of"]


@dataclass(frozen=True)
class Page:
    """One page of a list: its rows and, when more follow, the key of the last row."""

    rows: list
    next_key: tuple | None


def page_of(rows: list, limit: int, key) -> Page:
    """The page of ``rows`` (``limit`` + 1 asked for), keyed by ``key`` of its last row."""
    # The query asked for limit + 1 rows: one more means another page follows.
    if len(rows) <= limit:
        return Page(rows, None)
    return Page(rows[:limit], key(rows[limit - 1]))


def next_seq(db: OrmSession, model, session_id: str) -> int:
    """The next sequence number of ``model`` rows (utterances, events) in a session."""
    top = db.scalar(select(func.max(model.seq)).where(model.session_id == session_id))
    return (top or 0) + 1


def check_active(session: Session) -> None:
    """Raise ConflictError if ``session`` has ended."""
    if session.ended_at is not None:
        raise ConflictError(
            f"session '{session.id}' ended at {as_utc(session.ended_at).isoformat()} "
            f"({session.end_reason}); start a new session"
        )


class SessionOps:
    """Starting, ending, reading and listing sessions (a base of ``Service``)."""

    def start_session(self, station_id: str, session_id: str | None = None,
                      started_at: dt.datetime | None = None) -> tuple[Session, bool]:  # fmt: skip
        """Start a session on the station's open consent; ``(session, created)``.

        ``session_id`` / ``started_at``: a session the station opened itself while
        the back-end was down (consent ``always``), sent when it is back; asking
        again for one that exists returns it (``created`` False).

        Raises
        ------
        ConflictError
            If no unused, unexpired consent exists at the station, or the id is
            another station's session.
        """
        with self._tx() as db:
            if session_id is not None and (known := db.get(Session, session_id)) is not None:
                if known.station_id != station_id:
                    raise ConflictError(f"session '{session_id}' belongs to another station")
                return known, False
            consent = self._open_consent(db, station_id)
            if consent is None:
                raise ConflictError(
                    f"no consent at station '{station_id}': the visitor must press the buzzer "
                    "(POST /consent) before a session can start"
                )
            self._assign(db, consent)
            now = utcnow()
            video, audio = recording_setting(db, station_id)
            session = Session(
                id=session_id or str(uuid.uuid4()),
                station_id=station_id,
                consent_id=consent.id,
                started_at=min(as_utc(started_at), now) if started_at else now,
                condition=consent.condition,
                experiment_seed=consent.experiment_seed,
                assignment_index=consent.assignment_index,
                record_video=video,
                record_audio=audio,
            )
            consent.session_id = session.id
            # A second press of the same visitor must not outlive their session.
            end_open_consents(db, station_id, keep=consent.id)
            db.add(session)
        return session, True

    def _locked_session(self, db: OrmSession, session_id: str, active: bool) -> Session:
        session = db.scalars(
            select(Session).where(Session.id == session_id).with_for_update()
        ).first()
        if session is None:
            raise NotFoundError(f"session '{session_id}' does not exist")
        if active:
            check_active(session)
        return session

    def end_session(self, session_id: str, reason: str) -> Session:
        """End a session with ``reason`` (ConflictError if it already ended).

        Every consent of the station not used for a session ends with it (a
        press during the session was its visitor's): the next person presses again.
        """
        with self._tx() as db:
            session = self._locked_session(db, session_id, active=True)
            session.ended_at = utcnow()
            session.end_reason = reason
            end_open_consents(db, session.station_id)
        return session

    def get_session(self, session_id: str) -> tuple[Session, int, int]:
        """A session with its number of utterances and events."""
        with self._read() as db:
            session = db.get(Session, session_id)
            if session is None:
                raise NotFoundError(f"session '{session_id}' does not exist")
            n_utt = db.scalar(select(func.count()).where(Utterance.session_id == session_id))
            n_ev = db.scalar(select(func.count()).where(Event.session_id == session_id))
        return session, n_utt, n_ev

    def list_sessions(
        self,
        station_id: str | None = None,
        status: str | None = None,
        end_reason: str | None = None,
        started_after: dt.datetime | None = None,
        started_before: dt.datetime | None = None,
        limit: int = 100,
        offset: int = 0,
        after: tuple[dt.datetime, str] | None = None,
    ) -> Page:
        """Sessions matching every given filter, newest first, a page at a time.

        ``after`` is the ``(started_at, id)`` key of the previous page's last row
        (its ``next_key``); ``offset`` skips rows instead (kept for old clients).
        """
        stmt = select(Session)
        if after is not None:
            at, sid = after
            stmt = stmt.where(
                or_(Session.started_at < at, and_(Session.started_at == at, Session.id > sid))
            )
        if station_id is not None:
            stmt = stmt.where(Session.station_id == station_id)
        if status == "active":
            stmt = stmt.where(Session.ended_at.is_(None))
        elif status == "ended":
            stmt = stmt.where(Session.ended_at.is_not(None))
        if end_reason is not None:
            stmt = stmt.where(Session.end_reason == end_reason)
        if started_after is not None:
            stmt = stmt.where(Session.started_at >= started_after)
        if started_before is not None:
            stmt = stmt.where(Session.started_at < started_before)
        stmt = stmt.order_by(Session.started_at.desc(), Session.id).limit(limit + 1).offset(offset)
        with self._read() as db:
            rows = list(db.scalars(stmt))
        return page_of(rows, limit, lambda row: (as_utc(row.started_at), row.id))

    def _seq_page(self, model, session_id: str, after: int, limit: int) -> Page:
        with self._read() as db:
            if db.get(Session, session_id) is None:
                raise NotFoundError(f"session '{session_id}' does not exist")
            rows = list(
                db.scalars(
                    select(model)
                    .where(model.session_id == session_id, model.seq > after)
                    .order_by(model.seq)
                    .limit(limit + 1)
                )
            )
        return page_of(rows, limit, lambda row: (row.seq,))
