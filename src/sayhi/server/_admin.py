"""Maintenance: the audit log, retention, erasure and counts; the service's part for ``_api_admin``.

:class:`AdminOps` is a part of :class:`~sayhi.server._service.Service`
(one of its bases): every method is one transaction, blocking (run in the
worker threads). An erasure removes the recordings' rows with the sessions
and their files after the commit (``self.media``).
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import and_, delete, func, or_, select
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import AuditEntry, Consent, Event, Session, Utterance, flush_deleted, utcnow
from sayhi.server._errors import NotFoundError

__all__ = ["AdminOps"]


class AdminOps:
    """Audit log, purge, erasure of a session or a time window, stats (a base of ``Service``)."""

    def audit(self, action: str, detail: dict, actor: str = "admin") -> None:
        """Write one entry to the audit log."""
        with self._tx() as db:
            db.add(AuditEntry(at=utcnow(), actor=actor, action=action, detail=detail))

    def audit_log(self, limit: int = 100) -> list[AuditEntry]:
        """The latest audit entries, newest first."""
        with self._read() as db:
            return list(db.scalars(select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit)))

    def _erase(self, db: OrmSession, session_ids: list[str]) -> dict:
        # The recordings' rows go here; their files after the commit (_erase_files).
        counts = {"sessions": 0, "utterances": 0, "events": 0, "consents": 0, "media_files": 0}
        for chunk in (session_ids[i : i + 500] for i in range(0, len(session_ids), 500)):
            counts["media_files"] += self._erase_media_rows(db, chunk)
            counts["utterances"] += db.execute(
                delete(Utterance).where(Utterance.session_id.in_(chunk))
            ).rowcount
            counts["events"] += db.execute(
                delete(Event).where(Event.session_id.in_(chunk))
            ).rowcount
            counts["sessions"] += db.execute(delete(Session).where(Session.id.in_(chunk))).rowcount
            counts["consents"] += db.execute(
                delete(Consent).where(Consent.session_id.in_(chunk))
            ).rowcount
        return counts

    def purge(self, retention_days: float | None = None, actor: str = "admin") -> dict:
        """Delete every session and consent older than the retention period (audited)."""
        days = retention_days if retention_days is not None else self.config.retention_days
        cutoff = utcnow() - dt.timedelta(days=days)
        with self._tx() as db:
            ids = list(db.scalars(select(Session.id).where(Session.started_at < cutoff)))
            counts = self._erase(db, ids)
            counts["consents"] += db.execute(
                delete(Consent).where(Consent.given_at < cutoff)
            ).rowcount
        self.media.remove_sessions(ids)
        flush_deleted(self.engine)
        self.audit("purge", {"retention_days": days, "deleted": counts}, actor=actor)
        return counts

    def erase(
        self, session_id: str | None = None, window: tuple[dt.datetime, dt.datetime] | None = None
    ) -> dict:
        """Erase one session, or every session and consent touching a time window.

        The audit log gets the counts only: no session id, no time window (they
        would say when the person was there).

        Raises
        ------
        NotFoundError
            For an unknown ``session_id``.
        """
        with self._tx() as db:
            if session_id is not None:
                if db.get(Session, session_id) is None:
                    raise NotFoundError(f"session '{session_id}' does not exist")
                ids = [session_id]
                counts = self._erase(db, ids)
            else:
                start, end = window
                overlaps = and_(
                    Session.started_at <= end,
                    or_(Session.ended_at.is_(None), Session.ended_at >= start),
                )
                ids = list(db.scalars(select(Session.id).where(overlaps)))
                counts = self._erase(db, ids)
                counts["consents"] += db.execute(
                    delete(Consent).where(Consent.given_at >= start, Consent.given_at <= end)
                ).rowcount
        self.media.remove_sessions(ids)
        flush_deleted(self.engine)
        self.audit("erase", {"deleted": counts})
        return counts

    def stats(self) -> dict:
        """Counts for monitoring: sessions, utterances by source, conditions, latency."""
        with self._read() as db:
            sessions = db.scalar(select(func.count()).select_from(Session))
            active = db.scalar(select(func.count()).where(Session.ended_at.is_(None)))
            by_source = {
                src or "user": {
                    "count": n,
                    "mean_latency_ms": None if lat is None else round(lat, 2),
                }
                for src, n, lat in db.execute(
                    select(Utterance.source, func.count(), func.avg(Utterance.latency_ms))
                    .group_by(Utterance.source)
                    .order_by(Utterance.source)
                )
            }
            conditions = dict(
                db.execute(
                    select(Session.condition, func.count())
                    .where(Session.condition.is_not(None))
                    .group_by(Session.condition)
                ).all()
            )
            events = db.scalar(select(func.count()).select_from(Event))
            consents = db.scalar(select(func.count()).select_from(Consent))
        return {
            "sessions": sessions,
            "active_sessions": active,
            "utterances": by_source,
            "events": events,
            "consents": consents,
            "conditions": conditions,
        }
