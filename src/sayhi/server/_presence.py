"""Consent, presence and the experiment's conditions: the service's part for ``_api_presence``.

:class:`PresenceOps` is a part of :class:`~sayhi.server._service.Service`
(one of its bases): every method is one transaction over the service's
database (``self._tx``), blocking (run in the worker threads).
"""

from __future__ import annotations

import datetime as dt
import uuid

from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import Consent, Counter, utcnow
from sayhi.server._experiment import assign_condition

__all__ = ["PresenceOps", "end_open_consents"]


class PresenceOps:
    """Buzzer presses, presence, a consent's experiment condition (a base of ``Service``)."""

    def give_consent(self, station_id: str) -> Consent:
        """Record a buzzer press at ``station_id``."""
        now = utcnow()
        consent = Consent(
            id=str(uuid.uuid4()),
            station_id=station_id,
            given_at=now,
            expires_at=now + dt.timedelta(seconds=self.config.consent_ttl_s),
        )
        with self._tx() as db:
            db.add(consent)
        return consent

    def _open_consent(self, db: OrmSession, station_id: str) -> Consent | None:
        now = utcnow()
        stmt = (
            select(Consent)
            .where(
                Consent.station_id == station_id,
                Consent.session_id.is_(None),
                Consent.expires_at > now,
            )
            .order_by(Consent.given_at.desc())
            .limit(1)
            .with_for_update()
        )
        return db.scalars(stmt).first()

    def _assign(self, db: OrmSession, consent: Consent) -> None:
        if not self.config.experiment or consent.condition is not None:
            return
        seed = self.config.experiment_seed
        name = f"experiment:{seed}:{self.config.block_size}"
        counter = db.scalars(select(Counter).where(Counter.name == name).with_for_update()).first()
        if counter is None:
            try:
                with db.begin_nested():
                    counter = Counter(name=name, value=0)
                    db.add(counter)
            except IntegrityError:  # another request created it first
                counter = db.scalars(
                    select(Counter).where(Counter.name == name).with_for_update()
                ).one()
        index = counter.value
        counter.value = index + 1
        consent.condition = assign_condition(seed, index, self.config.block_size)
        consent.experiment_seed = seed
        consent.assignment_index = index

    def presence(self, station_id: str, present: bool) -> tuple[str, Consent | None]:
        """Tell the robot what to do about a person at ``station_id``.

        Nothing is stored unless the visitor consented; then the experiment
        condition is assigned (once per consent) and recorded with it. A
        consent belongs to one presence period: when the person leaves
        (``present`` false), a consent not yet used for a session ends, so the
        next person must press the buzzer again.

        Returns
        -------
        (action, consent)
            ``idle``, ``remind_consent``, ``greet``, ``listen`` or ``decide``.
        """
        if not present:
            with self._tx() as db:
                end_open_consents(db, station_id)
            return "idle", None
        with self._tx() as db:
            consent = self._open_consent(db, station_id)
            if consent is None:
                return "remind_consent", None
            self._assign(db, consent)
        action = {"greet_first": "greet", "listen_first": "listen"}.get(consent.condition, "decide")
        return action, consent


def end_open_consents(db: OrmSession, station_id: str, keep: str | None = None) -> None:
    """End every unexpired consent of ``station_id`` not used for a session (but ``keep``)."""
    now = utcnow()
    stmt = update(Consent).where(
        Consent.station_id == station_id, Consent.session_id.is_(None), Consent.expires_at > now
    )
    if keep is not None:
        stmt = stmt.where(Consent.id != keep)
    db.execute(stmt.values(expires_at=now))
