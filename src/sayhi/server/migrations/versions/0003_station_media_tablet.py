"""The paper's station: recording settings, media files of sessions, tablet tokens.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

TS = sa.DateTime(timezone=True)


def upgrade() -> None:
    op.create_table(
        "station_recording",
        sa.Column("station_id", sa.String(64), primary_key=True),
        sa.Column("video", sa.Boolean, nullable=False),
        sa.Column("audio", sa.Boolean, nullable=False),
        sa.Column("changed_at", TS, nullable=False),
    )
    # The setting in force when a session started (NULL: before 0003, recording off).
    op.add_column("sessions", sa.Column("record_video", sa.Boolean, nullable=True))
    op.add_column("sessions", sa.Column("record_audio", sa.Boolean, nullable=True))
    op.create_table(
        "media_files",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column(
            "session_id",
            sa.String(36),
            sa.ForeignKey("sessions.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("name", sa.String(48), nullable=False),
        sa.Column("content_type", sa.String(32), nullable=False),
        sa.Column("bytes", sa.BigInteger, nullable=False),
        sa.Column("sha256", sa.String(64), nullable=False),
        sa.Column("stored_at", TS, nullable=False),
        sa.UniqueConstraint("session_id", "name", name="uq_media_files_session_name"),
    )
    op.create_index("ix_media_files_session_id", "media_files", ["session_id"])
    op.create_table(
        "tablet_tokens",
        sa.Column("station_id", sa.String(64), primary_key=True),
        sa.Column("token_sha256", sa.String(64), nullable=False),
        sa.Column("created_at", TS, nullable=False),
    )
    op.create_index("ix_tablet_tokens_token_sha256", "tablet_tokens", ["token_sha256"])


def downgrade() -> None:
    op.drop_table("tablet_tokens")
    op.drop_table("media_files")
    with op.batch_alter_table("sessions") as batch:
        batch.drop_column("record_audio")
        batch.drop_column("record_video")
    op.drop_table("station_recording")
