"""The service: every operation on the database, each one transaction.

The HTTP layer (``_api_*``) only translates between JSON and these calls. A
write is committed before its call returns, so a 2xx answer means the row is
on disk. Per-session sequence numbers are taken under a lock on the session
row (PostgreSQL ``FOR UPDATE``; SQLite's ``BEGIN IMMEDIATE`` write lock).

:class:`Service` is made of one part per resource, as the routers are:
``_presence`` (consent, presence, the experiment's conditions),
``_sessions``, ``_utterances``, ``_events``, ``_admin`` (audit log,
retention, erasure, stats) and ``_station`` (recording settings, recordings,
the tablet). Each part is a base class whose methods use the transactions
defined here (``_tx``, ``_read``) and the other parts' methods through
``self``.

Every method is blocking (run in the worker threads) except
:meth:`Service.add_utterance`, which awaits the LLM on the event loop between
its two transactions, so a hanging model holds no thread and no database
connection; its intent matching (CPU work) runs in a worker thread too.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy import text
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session as OrmSession
from sqlalchemy.orm import sessionmaker

from sayhi.server._admin import AdminOps
from sayhi.server._config import ServerConfig
from sayhi.server._db import READ_ONLY
from sayhi.server._errors import ConflictError, NotFoundError
from sayhi.server._events import EventOps
from sayhi.server._manager import DialogueManager
from sayhi.server._media import MediaStore
from sayhi.server._presence import PresenceOps
from sayhi.server._sessions import Page, SessionOps
from sayhi.server._station import StationOps
from sayhi.server._utterances import UtteranceOps

__all__ = ["ConflictError", "NotFoundError", "Page", "Service"]


class Service(PresenceOps, SessionOps, UtteranceOps, EventOps, AdminOps, StationOps):
    """Sessions, consent, utterances, events and maintenance over one database.

    Each resource's operations come from its part (see the module's
    docstring); the recordings' files are in ``self.media``.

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
