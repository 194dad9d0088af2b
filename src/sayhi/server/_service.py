"""The service: every operation on the database, each one transaction.

The HTTP layer (``_api_*``) only translates between JSON and these calls. A
write is committed before its call returns, so a 2xx answer means the row is
on disk. Per-session sequence numbers are taken under a lock on the session
row (PostgreSQL ``FOR UPDATE``; SQLite's ``BEGIN IMMEDIATE`` write lock).

Every method is blocking (run in the worker threads) except
:meth:`Service.add_utterance`, which awaits the LLM on the event loop between
its two transactions, so a hanging model holds no thread and no database
connection; its intent matching (CPU work) runs in a worker thread too.
"""

from __future__ import annotations

import datetime as dt
import functools
import json
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import anyio.to_thread
from sqlalchemy import and_, delete, func, or_, select, text, update
from sqlalchemy.engine import Engine
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session as OrmSession
from sqlalchemy.orm import sessionmaker

from sayhi.server._config import ServerConfig
from sayhi.server._db import (
    READ_ONLY,
    AuditEntry,
    Consent,
    Counter,
    Event,
    Session,
    Utterance,
    as_utc,
    flush_deleted,
    utcnow,
)
from sayhi.server._dialogue import Turn
from sayhi.server._errors import ConflictError, NotFoundError
from sayhi.server._experiment import assign_condition
from sayhi.server._manager import Answer, DialogueManager
from sayhi.server._media import MediaStore
from sayhi.server._station import StationOps, recording_setting

__all__ = ["ConflictError", "NotFoundError", "Page", "Service"]


@dataclass(frozen=True)
class Page:
    """One page of a list: its rows and, when more follow, the key of the last row."""

    rows: list
    next_key: tuple | None


def _page(rows: list, limit: int, key) -> Page:
    # The query asked for limit + 1 rows: one more means another page follows.
    if len(rows) <= limit:
        return Page(rows, None)
    return Page(rows[:limit], key(rows[limit - 1]))


@dataclass
class _Stored:
    """What the first transaction of an utterance left: the row, and what comes next."""

    utterance: Utterance
    reply: Utterance | None = None
    history: list[Turn] | None = None  # None: nothing more to do


class Service(StationOps):
    """Sessions, consent, utterances, events and maintenance over one database.

    The station's recording settings, recordings and tablet come from
    :class:`StationOps`; the recordings' files are in ``self.media``.

    Parameters
    ----------
    engine : Engine
        A migrated database.
    config : ServerConfig
    dialogue : DialogueManager
    """

    def __init__(self, engine: Engine, config: ServerConfig, dialogue: DialogueManager):
        self.engine = engine
        self.config = config
        self.dialogue = dialogue
        self.media = MediaStore(config.media_folder())
        self._writer = sessionmaker(engine, expire_on_commit=False)
        self._reader = sessionmaker(
            engine.execution_options(**{READ_ONLY: True}), expire_on_commit=False
        )

    @contextmanager
    def _tx(self) -> Iterator[OrmSession]:
        """A writing transaction, committed on leaving the block."""
        with self._writer.begin() as db:
            yield db

    @contextmanager
    def _read(self) -> Iterator[OrmSession]:
        """A read-only transaction."""
        with self._reader.begin() as db:
            yield db

    def ping(self) -> None:
        """Run ``SELECT 1`` (raises SQLAlchemyError when the database is unreachable)."""
        with self._read() as db:
            db.execute(text("SELECT 1"))

    # --- consent, presence, experiment -------------------------------------------------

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
                _end_open_consents(db, station_id)
            return "idle", None
        with self._tx() as db:
            consent = self._open_consent(db, station_id)
            if consent is None:
                return "remind_consent", None
            self._assign(db, consent)
        action = {"greet_first": "greet", "listen_first": "listen"}.get(consent.condition, "decide")
        return action, consent

    # --- sessions ---------------------------------------------------------------------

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
            _end_open_consents(db, station_id, keep=consent.id)
            db.add(session)
        return session, True

    def _locked_session(self, db: OrmSession, session_id: str, active: bool) -> Session:
        session = db.scalars(
            select(Session).where(Session.id == session_id).with_for_update()
        ).first()
        if session is None:
            raise NotFoundError(f"session '{session_id}' does not exist")
        if active:
            _check_active(session)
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
            _end_open_consents(db, session.station_id)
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
        return _page(rows, limit, lambda row: (as_utc(row.started_at), row.id))

    # --- utterances and events --------------------------------------------------------

    @staticmethod
    def _next_seq(db: OrmSession, model, session_id: str) -> int:
        top = db.scalar(select(func.max(model.seq)).where(model.session_id == session_id))
        return (top or 0) + 1

    @staticmethod
    def _seq_by_time(db: OrmSession, session_id: str, spoken_at: dt.datetime) -> int:
        """The seq of an utterance spoken at ``spoken_at``: after those spoken before it.

        A station sends a say once it is over, so a visitor's words heard meanwhile
        arrive first: the later ones move up by one (the session is locked).
        """
        where = (Utterance.session_id == session_id,)
        later = db.scalar(select(func.min(Utterance.seq)).where(
            *where, Utterance.spoken_at > as_utc(spoken_at)))  # fmt: skip
        if later is None:
            return Service._next_seq(db, Utterance, session_id)
        # in two steps, so that no two rows share a seq on the way (a unique constraint)
        db.execute(update(Utterance).where(*where, Utterance.seq >= later)
                   .values(seq=-(Utterance.seq + 1)))  # fmt: skip
        db.execute(update(Utterance).where(*where, Utterance.seq < 0).values(seq=-Utterance.seq))
        return later

    async def add_utterance(
        self,
        session_id: str,
        speaker: str,
        text: str,
        at: dt.datetime | None = None,
        language: str | None = None,
        asr_confidence: float | None = None,
        client_ref: str | None = None,
    ) -> tuple[Utterance, Utterance | None, Answer | None]:
        """Store an utterance; for a user utterance, answer it and store the answer.

        A retry with a ``client_ref`` already stored returns the stored rows. An
        utterance that needs the LLM while every LLM slot is taken, or a user
        utterance while every matching slot is taken, is refused (LLMBusy)
        before anything is stored.

        Returns
        -------
        (utterance, reply, answer)
            ``reply`` is the robot's stored answer row, ``answer`` its provenance
            (both None for a robot utterance).
        """
        plan = await self.dialogue.plan_off_loop(text, language) if speaker == "user" else None
        with self.dialogue.reserve(plan):
            first = await _in_thread(
                self._store_utterance,
                session_id,
                speaker,
                text,
                at,
                language,
                asr_confidence,
                client_ref,
            )
            if first.history is None:
                reply = first.reply
                return first.utterance, reply, None if reply is None else _answer_of(reply)
            # The LLM may take seconds: answer outside any transaction, on the event loop.
            answer = await self.dialogue.answer(first.utterance.text, plan, first.history)
            reply = await _in_thread(self._store_answer, session_id, first.utterance, answer)
        return first.utterance, reply, answer

    def _store_utterance(
        self,
        session_id: str,
        speaker: str,
        text: str,
        at: dt.datetime | None,
        language: str | None,
        asr_confidence: float | None,
        client_ref: str | None,
    ) -> _Stored:
        # First transaction: the row (or the stored one of a retry) and the context.
        now = utcnow()
        with self._tx() as db:
            self._locked_session(db, session_id, active=True)
            stored = None
            if client_ref is not None:
                stored = db.scalars(
                    select(Utterance).where(
                        Utterance.session_id == session_id, Utterance.client_ref == client_ref
                    )
                ).first()
                if stored is not None and (stored.speaker, stored.text) != (speaker, text):
                    raise ConflictError(
                        f"client_ref '{client_ref}' was already used for a different utterance "
                        "in this session; use a new client_ref"
                    )
            if stored is not None:
                reply = db.scalars(select(Utterance).where(Utterance.reply_to == stored.id)).first()
                if speaker == "robot" or reply is not None:
                    return _Stored(stored, reply)
                utterance = stored  # the answer was lost before it was stored: answer now
            else:
                utterance = Utterance(
                    session_id=session_id,
                    seq=self._seq_by_time(db, session_id, at or now),
                    speaker=speaker,
                    text=text,
                    spoken_at=at or now,
                    received_at=now,
                    language=language,
                    asr_confidence=asr_confidence,
                    client_ref=client_ref,
                    source=None if speaker == "user" else "robot",
                )
                db.add(utterance)
                db.flush()
            if speaker == "robot":
                return _Stored(utterance)
            return _Stored(utterance, history=self._history(db, session_id, utterance.seq))

    def _history(self, db: OrmSession, session_id: str, before_seq: int) -> list[Turn]:
        # Only the turns the LLM will see are read, newest first, then put in order.
        n = self.config.history_turns
        if n == 0:
            return []
        rows = db.execute(
            select(Utterance.speaker, Utterance.text)
            .where(Utterance.session_id == session_id, Utterance.seq < before_seq)
            .order_by(Utterance.seq.desc())
            .limit(n)
        ).all()
        return [Turn(speaker, said) for speaker, said in reversed(rows)]

    def _store_answer(self, session_id: str, utterance: Utterance, answer: Answer) -> Utterance:
        with self._tx() as db:
            self._locked_session(db, session_id, active=False)
            # A concurrent retry of the same client_ref may have answered first.
            earlier = db.scalars(
                select(Utterance).where(Utterance.reply_to == utterance.id)
            ).first()
            if earlier is not None:
                return earlier
            now = utcnow()
            # on the station's clock: the question's time and what answering it took here
            made = as_utc(utterance.spoken_at) + (now - as_utc(utterance.received_at))
            reply = Utterance(
                session_id=session_id,
                seq=self._seq_by_time(db, session_id, made),
                speaker="robot",
                text=answer.text,
                spoken_at=made,
                received_at=now,
                language=answer.language,
                source=answer.source,
                intent=answer.intent,
                score=answer.score,
                latency_ms=answer.latency_ms,
                reply_to=utterance.id,
            )
            db.add(reply)
        return reply

    def utterances(self, session_id: str, after: int = 0, limit: int = 500) -> Page:
        """The session's utterances in order, those with ``seq > after``, a page at a time.

        Raises
        ------
        NotFoundError
            For an unknown session id.
        """
        return self._seq_page(Utterance, session_id, after, limit)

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
        return _page(rows, limit, lambda row: (row.seq,))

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
            seq = self._next_seq(db, Event, session_id)
            out = []
            for type_, data, at, client_ref in events:
                stored = self._stored_event(db, session_id, type_, data, client_ref)
                if stored is None:
                    _check_active(session)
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

    # --- maintenance ------------------------------------------------------------------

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


def _end_open_consents(db: OrmSession, station_id: str, keep: str | None = None) -> None:
    """End every unexpired consent of ``station_id`` not used for a session (but ``keep``)."""
    now = utcnow()
    stmt = update(Consent).where(
        Consent.station_id == station_id, Consent.session_id.is_(None), Consent.expires_at > now
    )
    if keep is not None:
        stmt = stmt.where(Consent.id != keep)
    db.execute(stmt.values(expires_at=now))


def _as_json(data) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"))


def _check_active(session: Session) -> None:
    if session.ended_at is not None:
        raise ConflictError(
            f"session '{session.id}' ended at {as_utc(session.ended_at).isoformat()} "
            f"({session.end_reason}); start a new session"
        )


async def _in_thread(fn, *args):
    """Run blocking database work in a worker thread, off the event loop."""
    return await anyio.to_thread.run_sync(functools.partial(fn, *args))


def _answer_of(reply: Utterance) -> Answer:
    return Answer(
        text=reply.text,
        source=reply.source,
        intent=reply.intent,
        score=reply.score or 0.0,
        language=reply.language or "",
        latency_ms=reply.latency_ms or 0.0,
    )
