"""Events of a session: the service's part for ``_api_events``.

:class:`EventOps` is a part of :class:`~sayhi.server._service.Service`
(one of its bases): every method is one transaction, blocking (run in the
worker threads).
"""

from __future__ import annotations

import datetime as dt
import json

from sqlalchemy import select
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import Event, utcnow
from sayhi.server._errors import ConflictError
from sayhi.server._sessions import Page, check_active, next_seq

__all__ = ["EventOps"]


class EventOps:
    """Appending events to a session and reading them back (a base of ``Service``)."""

    def add_event(
        self,
        session_id: str,
        type_: str,
        data: dict,
        at: dt.datetime | None = None,
        client_ref: str | None = None,
    ) -> Event:
        """Append an event to an active session.

        A retry with a ``client_ref`` already stored returns the stored event
        (also after the session ended); the same ``client_ref`` with another
        type or data is a ConflictError.
        """
        return self.add_events(session_id, [(type_, data, at, client_ref)])[0]

    def add_events(self, session_id: str, events: list[tuple]) -> list[Event]:
        """Append ``(type, data, at, client_ref)`` events in order, in one transaction.

        Each is stored as :meth:`add_event` stores one; any refusal refuses them all.
        """
        with self._tx() as db:
            session = self._locked_session(db, session_id, active=False)
            seq = next_seq(db, Event, session_id)
            out = []
            for type_, data, at, client_ref in events:
                stored = self._stored_event(db, session_id, type_, data, client_ref)
                if stored is None:
                    check_active(session)
                    stored = Event(session_id=session_id, seq=seq, type=type_,
                                   at=at or utcnow(), data=data, client_ref=client_ref)  # fmt: skip
                    db.add(stored)
                    seq += 1
                out.append(stored)
        return out

    @staticmethod
    def _stored_event(db: OrmSession, session_id: str, type_: str, data: dict,
                      client_ref: str | None) -> Event | None:  # fmt: skip
        """The event already stored under ``client_ref`` (a retry), if it is the same one."""
        if client_ref is None:
            return None
        stored = db.scalars(
            select(Event).where(Event.session_id == session_id, Event.client_ref == client_ref)
        ).first()
        # As JSON: in Python true == 1 == 1.0, so {"a": true} "equalled" {"a": 1}.
        if stored is not None and (stored.type != type_ or _as_json(stored.data) != _as_json(data)):
            raise ConflictError(
                f"client_ref '{client_ref}' was already used for a different event "
                "in this session; use a new client_ref"
            )
        return stored

    def events(self, session_id: str, after: int = 0, limit: int = 500) -> Page:
        """The session's events in order, those with ``seq > after``, a page at a time.

        Raises
        ------
        NotFoundError
            For an unknown session id.
        """
        return self._seq_page(Event, session_id, after, limit)


def _as_json(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))
