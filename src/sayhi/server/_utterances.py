"""Utterances and their answers: the service's part for ``_api_utterances``.

:class:`UtteranceOps` is a part of :class:`~sayhi.server._service.Service`
(one of its bases). :meth:`UtteranceOps.add_utterance` awaits the LLM on the
event loop between its two transactions, so a hanging model holds no
thread and no database connection; its intent matching (CPU work) runs in
a worker thread too.
"""

from __future__ import annotations

import datetime as dt
import functools
from dataclasses import dataclass

import anyio.to_thread
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import Utterance, as_utc, utcnow
from sayhi.server._dialogue import Turn
from sayhi.server._errors import ConflictError
from sayhi.server._manager import Answer
from sayhi.server._sessions import Page, next_seq

__all__ = ["UtteranceOps"]


@dataclass
class _Stored:
    """What the first transaction of an utterance left: the row, and what comes next."""

    utterance: Utterance
    reply: Utterance | None = None
    history: list[Turn] | None = None  # None: nothing more to do


class UtteranceOps:
    """Storing utterances, answering the visitor's, reading them back (a base of ``Service``)."""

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
            return next_seq(db, Utterance, session_id)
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
