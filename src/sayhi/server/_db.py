"""Persistence: the tables, the engine (SQLite WAL or PostgreSQL) and the migrations.

The schema is owned by the Alembic migrations shipped in
``sayhi/server/migrations``; the ORM classes here mirror them (a test checks
that they agree). An acknowledged write is committed before the answer leaves
the server: SQLite runs in WAL mode with ``synchronous=FULL``, so a killed
process (or a power cut) loses nothing that was acknowledged.

Privacy at this level: SQL parameters (what visitors said) never appear in
SQLAlchemy's error messages (``hide_parameters``); an SQLite database is
created 0600 (its WAL and shared-memory files inherit the mode) in a folder
created 0700, deletes overwrite the freed bytes (``secure_delete``), and
:func:`flush_deleted` checkpoints the WAL after an erasure.
"""

from __future__ import annotations

import datetime as dt
import logging
import os
from pathlib import Path

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    UniqueConstraint,
    create_engine,
    event,
    text,
)
from sqlalchemy.engine import URL, Engine, make_url
from sqlalchemy.exc import ArgumentError, SQLAlchemyError
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from sayhi.errors import ConfigError, DatabaseError

__all__ = [
    "READ_ONLY",
    "AuditEntry",
    "Base",
    "Consent",
    "Counter",
    "Event",
    "MediaFile",
    "Session",
    "StationRecording",
    "TabletToken",
    "Utterance",
    "as_utc",
    "create_db_engine",
    "flush_deleted",
    "migrate",
    "safe_url",
    "utcnow",
]


#: Execution option marking a transaction that only reads (SQLite: no write lock).
READ_ONLY = "sayhi_read_only"


def utcnow() -> dt.datetime:
    """The current time, timezone-aware UTC."""
    return dt.datetime.now(dt.UTC)


def as_utc(value: dt.datetime | None) -> dt.datetime | None:
    """A stored time as aware UTC (SQLite gives naive datetimes back; all are UTC)."""
    if value is not None and value.tzinfo is None:
        return value.replace(tzinfo=dt.UTC)
    return value


class Base(DeclarativeBase):
    """Declarative base of the server's tables."""


_TS = DateTime(timezone=True)


class Consent(Base):
    """A buzzer press at a station: the visitor agreed to the data-privacy terms."""

    __tablename__ = "consents"
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    station_id: Mapped[str] = mapped_column(String(64), index=True)
    given_at: Mapped[dt.datetime] = mapped_column(_TS, index=True)
    expires_at: Mapped[dt.datetime] = mapped_column(_TS)
    session_id: Mapped[str | None] = mapped_column(String(36), nullable=True)
    condition: Mapped[str | None] = mapped_column(String(16), nullable=True)
    experiment_seed: Mapped[int | None] = mapped_column(Integer, nullable=True)
    assignment_index: Mapped[int | None] = mapped_column(Integer, nullable=True)


class Session(Base):
    """One interaction: from start to end, with its experiment condition."""

    __tablename__ = "sessions"
    id: Mapped[str] = mapped_column(String(36), primary_key=True)
    station_id: Mapped[str] = mapped_column(String(64), index=True)
    consent_id: Mapped[str] = mapped_column(String(36))
    started_at: Mapped[dt.datetime] = mapped_column(_TS, index=True)
    ended_at: Mapped[dt.datetime | None] = mapped_column(_TS, nullable=True)
    end_reason: Mapped[str | None] = mapped_column(String(16), nullable=True)
    condition: Mapped[str | None] = mapped_column(String(16), nullable=True)
    experiment_seed: Mapped[int | None] = mapped_column(Integer, nullable=True)
    assignment_index: Mapped[int | None] = mapped_column(Integer, nullable=True)
    # The station's recording setting when the session started (None: off, before 0003).
    record_video: Mapped[bool | None] = mapped_column(Boolean, nullable=True)
    record_audio: Mapped[bool | None] = mapped_column(Boolean, nullable=True)


class Utterance(Base):
    """What the user or the robot said, in order; robot answers carry their provenance."""

    __tablename__ = "utterances"
    __table_args__ = (
        UniqueConstraint("session_id", "seq", name="uq_utterances_session_seq"),
        UniqueConstraint("session_id", "client_ref", name="uq_utterances_session_ref"),
        # One answer per user utterance, also under concurrent retries.
        UniqueConstraint("reply_to", name="uq_utterances_reply_to"),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("sessions.id", ondelete="CASCADE"), index=True
    )
    seq: Mapped[int] = mapped_column(Integer)
    speaker: Mapped[str] = mapped_column(String(8))
    text: Mapped[str] = mapped_column(Text)
    spoken_at: Mapped[dt.datetime] = mapped_column(_TS)
    received_at: Mapped[dt.datetime] = mapped_column(_TS)
    language: Mapped[str | None] = mapped_column(String(8), nullable=True)
    asr_confidence: Mapped[float | None] = mapped_column(Float, nullable=True)
    client_ref: Mapped[str | None] = mapped_column(String(64), nullable=True)
    source: Mapped[str | None] = mapped_column(String(16), nullable=True)
    intent: Mapped[str | None] = mapped_column(String(64), nullable=True)
    score: Mapped[float | None] = mapped_column(Float, nullable=True)
    latency_ms: Mapped[float | None] = mapped_column(Float, nullable=True)
    reply_to: Mapped[int | None] = mapped_column(Integer, nullable=True)


class Event(Base):
    """A time-stamped event of a session (timing decision, presence, greeting...)."""

    __tablename__ = "events"
    __table_args__ = (
        UniqueConstraint("session_id", "seq", name="uq_events_session_seq"),
        # A retried event (same client_ref) is stored once (migration 0002).
        Index("uq_events_session_ref", "session_id", "client_ref", unique=True),
    )
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("sessions.id", ondelete="CASCADE"), index=True
    )
    seq: Mapped[int] = mapped_column(Integer)
    type: Mapped[str] = mapped_column(String(32))
    at: Mapped[dt.datetime] = mapped_column(_TS)
    data: Mapped[dict] = mapped_column(JSON)
    client_ref: Mapped[str | None] = mapped_column(String(64), nullable=True)


class Counter(Base):
    """Next allocation index of an experiment seed (no personal data)."""

    __tablename__ = "counters"
    name: Mapped[str] = mapped_column(String(64), primary_key=True)
    value: Mapped[int] = mapped_column(Integer)


class StationRecording(Base):
    """What a station may record (video, audio); a station never set records nothing."""

    __tablename__ = "station_recording"
    station_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    video: Mapped[bool] = mapped_column(Boolean)
    audio: Mapped[bool] = mapped_column(Boolean)
    changed_at: Mapped[dt.datetime] = mapped_column(_TS)


class MediaFile(Base):
    """A recording of a session stored on disk (``MEDIA_DIR/<session id>/<name>``)."""

    __tablename__ = "media_files"
    __table_args__ = (UniqueConstraint("session_id", "name", name="uq_media_files_session_name"),)
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    session_id: Mapped[str] = mapped_column(
        String(36), ForeignKey("sessions.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(48))
    content_type: Mapped[str] = mapped_column(String(32))
    bytes: Mapped[int] = mapped_column(BigInteger)
    sha256: Mapped[str] = mapped_column(String(64))
    stored_at: Mapped[dt.datetime] = mapped_column(_TS)


class TabletToken(Base):
    """The visitor tablet's token of a station, kept only as its SHA-256."""

    __tablename__ = "tablet_tokens"
    station_id: Mapped[str] = mapped_column(String(64), primary_key=True)
    token_sha256: Mapped[str] = mapped_column(String(64), index=True)
    created_at: Mapped[dt.datetime] = mapped_column(_TS)


class AuditEntry(Base):
    """One maintenance action: who, when, what (never personal data)."""

    __tablename__ = "audit_log"
    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    at: Mapped[dt.datetime] = mapped_column(_TS, index=True)
    actor: Mapped[str] = mapped_column(String(16))
    action: Mapped[str] = mapped_column(String(32))
    detail: Mapped[dict] = mapped_column(JSON)


def safe_url(url: str | URL) -> str:
    """The database URL with its password hidden, for messages."""
    try:
        return make_url(url).render_as_string(hide_password=True)
    except ArgumentError:
        return "<invalid database URL>"


def create_db_engine(url: str) -> Engine:
    """Create the engine for ``url`` (``sqlite:///file.db`` or ``postgresql+psycopg://...``).

    Raises
    ------
    ConfigError
        If the URL is malformed or names a database driver that is not installed.
    """
    try:
        parsed = make_url(url)
    except ArgumentError as exc:
        raise ConfigError(f"database URL {url!r} is not valid: {exc}") from exc
    try:
        if parsed.get_backend_name() == "sqlite":
            if parsed.database and parsed.database != ":memory:":
                _private_sqlite_file(Path(parsed.database).expanduser())
            engine = create_engine(
                parsed,
                connect_args={"timeout": 30, "check_same_thread": False},
                hide_parameters=True,
            )
            _sqlite_pragmas(engine)
        else:
            engine = create_engine(
                parsed, pool_pre_ping=True, pool_size=10, max_overflow=20, hide_parameters=True
            )
    except (ArgumentError, ImportError) as exc:  # e.g. an uninstalled driver
        raise ConfigError(f"cannot use database {safe_url(parsed)}: {exc}") from exc
    except OSError as exc:
        raise ConfigError(f"cannot create database {safe_url(parsed)}: {exc}") from exc
    return engine


def _private_sqlite_file(path: Path) -> None:
    # SQLite creates its files 0644 and gives the -wal and -shm files the mode of
    # the database file: create that one 0600 first, in a folder created 0700.
    if not path.parent.exists():
        path.parent.mkdir(parents=True, mode=0o700)
    os.close(os.open(path, os.O_RDWR | os.O_CREAT, 0o600))
    for name in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
        if name.exists() and name.stat().st_uid == os.getuid():
            os.chmod(name, 0o600)  # one written by an older sayhi


def _sqlite_pragmas(engine: Engine) -> None:
    @event.listens_for(engine, "connect")
    def _on_connect(dbapi_connection, _record):
        # Let SQLAlchemy, not the sqlite3 module, open transactions (see "begin").
        dbapi_connection.isolation_level = None
        cur = dbapi_connection.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        # FULL: a committed transaction survives a power cut, not only a crash.
        cur.execute("PRAGMA synchronous=FULL")
        cur.execute("PRAGMA foreign_keys=ON")
        cur.execute("PRAGMA busy_timeout=30000")
        # Deleted rows are overwritten, not only unlinked (erasure means erased).
        cur.execute("PRAGMA secure_delete=ON")
        cur.close()

    @event.listens_for(engine, "begin")
    def _on_begin(conn):
        # A writing transaction takes the write lock up front: a deferred one that
        # reads, then writes, fails with SQLITE_BUSY under concurrency instead of
        # waiting. Readers (READ_ONLY) stay deferred and run beside the writer (WAL).
        read_only = conn.get_execution_options().get(READ_ONLY, False)
        conn.exec_driver_sql("BEGIN" if read_only else "BEGIN IMMEDIATE")


def flush_deleted(engine: Engine) -> None:
    """After deleting personal data: move the WAL into the database file and empty it.

    The WAL keeps the pages as they were until a checkpoint; ``TRUNCATE``
    copies the current pages (deleted rows zeroed by ``secure_delete``) into
    the database file and truncates the WAL to zero bytes. PostgreSQL: nothing
    (its dead rows go with the next vacuum).
    """
    if engine.dialect.name != "sqlite":
        return
    raw = engine.raw_connection()
    try:
        busy, _, _ = raw.cursor().execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
    finally:
        raw.close()
    if busy:
        logging.getLogger("sayhi.server").warning(
            "WAL checkpoint after an erasure was blocked by a reader; the next one completes it"
        )


def migrate(engine: Engine, revision: str = "head") -> str:
    """Bring the database schema to ``revision`` with the shipped Alembic migrations.

    Returns
    -------
    str
        The revision the database is at afterwards.

    Raises
    ------
    DatabaseError
        If the database cannot be reached.
    ConfigError
        If it is at a revision this version does not know (a newer sayhi wrote it).
    """
    from alembic import command
    from alembic.config import Config
    from alembic.runtime.migration import MigrationContext
    from alembic.util import CommandError

    cfg = Config()
    cfg.set_main_option("script_location", str(Path(__file__).parent / "migrations"))
    try:
        with engine.begin() as conn:
            conn.execute(text("SELECT 1"))
            cfg.attributes["connection"] = conn
            command.upgrade(cfg, revision)
            return MigrationContext.configure(conn).get_current_revision() or "base"
    except CommandError as exc:
        raise ConfigError(
            f"database {safe_url(engine.url)} cannot be migrated: {exc} "
            "(was it written by a newer sayhi?)"
        ) from exc
    except SQLAlchemyError as exc:
        reason = str(getattr(exc, "orig", exc)).strip().splitlines()[0][:200]
        raise DatabaseError(
            f"cannot reach database {safe_url(engine.url)}: {reason} "
            "(is the server running and the URL right?)"
        ) from exc
