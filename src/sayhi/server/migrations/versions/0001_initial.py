"""Initial schema: consents, sessions, utterances, events, counters, audit log.

Revision ID: 0001
Revises:
Create Date: 2026-12-13
"""

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def upgrade() -> None:
    _consents()
    _sessions()
    _utterances()
    _events()
    _counters()
    _audit_log()


def downgrade() -> None:
    for table in ("audit_log", "counters", "events", "utterances", "sessions", "consents"):
        op.drop_table(table)


def _consents() -> None:
    op.create_table(
        "consents",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("station_id", sa.String(64), nullable=False),
        sa.Column("given_at", TS, nullable=False),
        sa.Column("expires_at", TS, nullable=False),
        sa.Column("session_id", sa.String(36), nullable=True),
        sa.Column("condition", sa.String(16), nullable=True),
        sa.Column("experiment_seed", sa.Integer, nullable=True),
        sa.Column("assignment_index", sa.Integer, nullable=True),
    )
    op.create_index("ix_consents_station_id", "consents", ["station_id"])
    op.create_index("ix_consents_given_at", "consents", ["given_at"])


def _sessions() -> None:
    op.create_table(
        "sessions",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("station_id", sa.String(64), nullable=False),
        sa.Column("consent_id", sa.String(36), nullable=False),
        sa.Column("started_at", TS, nullable=False),
        sa.Column("ended_at", TS, nullable=True),
        sa.Column("end_reason", sa.String(16), nullable=True),
        sa.Column("condition", sa.String(16), nullable=True),
        sa.Column("experiment_seed", sa.Integer, nullable=True),
        sa.Column("assignment_index", sa.Integer, nullable=True),
    )
    op.create_index("ix_sessions_station_id", "sessions", ["station_id"])
    op.create_index("ix_sessions_started_at", "sessions", ["started_at"])


def _utterances() -> None:
    op.create_table(
        "utterances",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column(
            "session_id",
            sa.String(36),
            sa.ForeignKey("sessions.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("seq", sa.Integer, nullable=False),
        sa.Column("speaker", sa.String(8), nullable=False),
        sa.Column("text", sa.Text, nullable=False),
        sa.Column("spoken_at", TS, nullable=False),
        sa.Column("received_at", TS, nullable=False),
        sa.Column("language", sa.String(8), nullable=True),
        sa.Column("asr_confidence", sa.Float, nullable=True),
        sa.Column("client_ref", sa.String(64), nullable=True),
        sa.Column("source", sa.String(16), nullable=True),
        sa.Column("intent", sa.String(64), nullable=True),
        sa.Column("score", sa.Float, nullable=True),
        sa.Column("latency_ms", sa.Float, nullable=True),
        sa.Column("reply_to", sa.Integer, nullable=True),
        sa.UniqueConstraint("session_id", "seq", name="uq_utterances_session_seq"),
        sa.UniqueConstraint("session_id", "client_ref", name="uq_utterances_session_ref"),
        sa.UniqueConstraint("reply_to", name="uq_utterances_reply_to"),
    )
    op.create_index("ix_utterances_session_id", "utterances", ["session_id"])


def _events() -> None:
    op.create_table(
        "events",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column(
            "session_id",
            sa.String(36),
            sa.ForeignKey("sessions.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("seq", sa.Integer, nullable=False),
        sa.Column("type", sa.String(32), nullable=False),
        sa.Column("at", TS, nullable=False),
        sa.Column("data", sa.JSON, nullable=False),
        sa.UniqueConstraint("session_id", "seq", name="uq_events_session_seq"),
    )
    op.create_index("ix_events_session_id", "events", ["session_id"])


def _counters() -> None:
    op.create_table(
        "counters",
        sa.Column("name", sa.String(64), primary_key=True),
        sa.Column("value", sa.Integer, nullable=False),
    )


def _audit_log() -> None:
    op.create_table(
        "audit_log",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("at", TS, nullable=False),
        sa.Column("actor", sa.String(16), nullable=False),
        sa.Column("action", sa.String(32), nullable=False),
        sa.Column("detail", sa.JSON, nullable=False),
    )
    op.create_index("ix_audit_log_at", "audit_log", ["at"])
