"""The paper's station in the service: recording settings, recordings, the visitor's tablet.

:class:`StationOps` is a part of :class:`~sayhi.server._service.Service`
(its base class): every method is one transaction over the service's
database, blocking (run in the worker threads).

- Recording: an admin sets per station whether video and audio may be
  recorded (default: neither); a session keeps the setting in force when it
  started, and a recording of a kind that was off then is refused.
- Recordings: the file is placed by :class:`~sayhi.server._media.MediaStore`
  while the session row is locked, so an erasure either comes first (the
  upload is refused) or removes the file with the session.
- The tablet: one random token per station, kept as its SHA-256; the
  dialogue it shows is the station's current session's, nothing else.
"""

from __future__ import annotations

import hashlib
import secrets
from pathlib import Path

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session as OrmSession

from sayhi.server._db import (
    Consent,
    Event,
    MediaFile,
    Session,
    StationRecording,
    TabletToken,
    Utterance,
    as_utc,
    utcnow,
)
from sayhi.server._errors import ConflictError, NotFoundError

__all__ = ["TABLET_IDLE_S", "TABLET_TURNS", "StationOps", "recording_setting", "token_digest"]

#: The most recent utterances the tablet shows.
TABLET_TURNS = 40
#: Seconds without anything from an open session (start, event, utterance) after which the
#: tablet leaves it: a live session sends its ``latency`` record once a second.
TABLET_IDLE_S = 120.0


def token_digest(token: str) -> str:
    """The SHA-256 (hex) a tablet token is stored as."""
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


class StationOps:
    """Recording settings, recordings and tablet tokens (a base of ``Service``)."""

    # --- recording settings ---------------------------------------------------------

    def set_recording(self, station_id: str, video: bool, audio: bool) -> StationRecording:
        """Set what ``station_id`` may record from its next session on (audited)."""
        with self._tx() as db:
            row = db.get(StationRecording, station_id, with_for_update=True)
            if row is None:
                row = StationRecording(station_id=station_id)
                db.add(row)
            row.video, row.audio, row.changed_at = video, audio, utcnow()
        self.audit("recording_set", {"station_id": station_id, "video": video, "audio": audio})
        return row

    def recordings(self) -> list[StationRecording]:
        """Every station's recording setting, by station id."""
        with self._read() as db:
            return list(db.scalars(select(StationRecording).order_by(StationRecording.station_id)))

    def recording_of(self, station_id: str) -> tuple[bool, bool]:
        """``(video, audio)`` of a station now; ``(False, False)`` if never set."""
        with self._read() as db:
            return recording_setting(db, station_id)

    # --- recordings of sessions -----------------------------------------------------

    def check_media(self, session_id: str, kind: str) -> None:
        """Raise unless a recording of ``kind`` may be stored for the session.

        Raises
        ------
        NotFoundError
            For an unknown session.
        ConflictError
            Without consent, or when recording ``kind`` was off at the session's start.
        """
        with self._read() as db:
            self._media_session(db, session_id, kind, lock=False)

    def _media_session(self, db: OrmSession, session_id: str, kind: str, lock: bool) -> Session:
        session = (
            self._locked_session(db, session_id, active=False)
            if lock
            else self._known_session(db, session_id)
        )
        if db.scalar(select(Consent.id).where(Consent.session_id == session_id)) is None:
            raise ConflictError(f"session '{session_id}' has no consent: nothing is recorded")
        allowed = session.record_video if kind == "video" else session.record_audio
        if not allowed:
            raise ConflictError(
                f"{kind} recording was off at station '{session.station_id}' when session "
                f"'{session_id}' started (PUT /admin/recording sets it for the next session)"
            )
        return session

    def _known_session(self, db: OrmSession, session_id: str) -> Session:
        session = db.get(Session, session_id)
        if session is None:
            raise NotFoundError(f"session '{session_id}' does not exist")
        return session

    def store_media(
        self, session_id: str, name: str, content_type: str, kind: str, upload: dict
    ) -> MediaFile:
        """Place a finished upload (``upload``: ``path``, ``bytes``, ``sha256``) and record it.

        The permission is checked again under the session's lock; an earlier
        file of the same name is replaced (file and row).
        """
        with self._tx() as db:
            self._media_session(db, session_id, kind, lock=True)
            row = db.scalars(
                select(MediaFile).where(MediaFile.session_id == session_id, MediaFile.name == name)
            ).first()
            if row is None:
                row = MediaFile(session_id=session_id, name=name)
                db.add(row)
            row.content_type, row.bytes, row.sha256 = (
                content_type,
                upload["bytes"],
                upload["sha256"],
            )
            row.stored_at = utcnow()
            db.flush()
            self.media.place(upload["path"], session_id, name)
        return row

    def media_files(self, session_id: str) -> list[MediaFile]:
        """The session's recordings, by name (NotFoundError for an unknown session)."""
        with self._read() as db:
            self._known_session(db, session_id)
            stmt = select(MediaFile).where(MediaFile.session_id == session_id)
            return list(db.scalars(stmt.order_by(MediaFile.name)))

    def media_file(self, session_id: str, name: str) -> tuple[MediaFile, Path]:
        """One recording's row and file (NotFoundError when either is unknown)."""
        with self._read() as db:
            self._known_session(db, session_id)
            row = db.scalars(
                select(MediaFile).where(MediaFile.session_id == session_id, MediaFile.name == name)
            ).first()
        if row is None:
            raise NotFoundError(f"session '{session_id}' has no recording '{name}'")
        return row, self.media.path(session_id, name)

    def _erase_media_rows(self, db: OrmSession, session_ids: list[str]) -> int:
        return db.execute(delete(MediaFile).where(MediaFile.session_id.in_(session_ids))).rowcount

    # --- the visitor's tablet -------------------------------------------------------

    def new_tablet_token(self, station_id: str) -> str:
        """A new random tablet token for ``station_id``; the old one stops working (audited)."""
        token = secrets.token_urlsafe(32)
        with self._tx() as db:
            row = db.get(TabletToken, station_id, with_for_update=True)
            if row is None:
                row = TabletToken(station_id=station_id)
                db.add(row)
            row.token_sha256, row.created_at = token_digest(token), utcnow()
        self.audit("tablet_token", {"station_id": station_id})
        return token

    def tablet_station(self, token: str) -> str | None:
        """The station whose current tablet token ``token`` is; None for no station's."""
        with self._read() as db:
            return db.scalar(
                select(TabletToken.station_id).where(
                    TabletToken.token_sha256 == token_digest(token)
                )
            )

    def tablet_dialogue(self, station_id: str) -> dict:
        """What the station's tablet shows: its current session's last utterances.

        Empty when no session is running there (before consent, between
        sessions, after one ended, and once the newest open session has sent
        nothing for :data:`TABLET_IDLE_S`: a session its station left open
        when it died); ``language`` is the visitor's latest one.
        """
        with self._read() as db:
            sid = db.scalar(
                select(Session.id)
                .where(Session.station_id == station_id, Session.ended_at.is_(None))
                .order_by(Session.started_at.desc())
                .limit(1)
            )
            if sid is not None and _idle_s(db, sid) > TABLET_IDLE_S:
                sid = None  # left open by a station that died: not the visitor's now
            rows = [] if sid is None else db.execute(
                select(Utterance.seq, Utterance.speaker, Utterance.text, Utterance.language)
                .where(Utterance.session_id == sid)
                .order_by(Utterance.seq.desc())
                .limit(TABLET_TURNS)
            ).all()  # fmt: skip
        turns = [
            {"seq": seq, "speaker": speaker, "text": text, "language": language}
            for seq, speaker, text, language in reversed(rows)
        ]
        said = [t["language"] for t in turns if t["speaker"] == "user" and t["language"]]
        return {"active": sid is not None, "language": said[-1] if said else None,
                "utterances": turns}  # fmt: skip


def _idle_s(db: OrmSession, session_id: str) -> float:
    """Seconds since the session's latest sign of life: its start (the server's clock), its
    latest event (``at``, the station's clock) or utterance received (the server's)."""
    latest = [
        db.scalar(select(Session.started_at).where(Session.id == session_id)),
        db.scalar(select(func.max(Event.at)).where(Event.session_id == session_id)),
        db.scalar(
            select(func.max(Utterance.received_at)).where(Utterance.session_id == session_id)
        ),
    ]
    return (utcnow() - max(as_utc(t) for t in latest if t is not None)).total_seconds()


def recording_setting(db: OrmSession, station_id: str) -> tuple[bool, bool]:
    """The station's ``(video, audio)`` setting in transaction ``db``; off if never set."""
    row = db.get(StationRecording, station_id)
    return (False, False) if row is None else (row.video, row.audio)
