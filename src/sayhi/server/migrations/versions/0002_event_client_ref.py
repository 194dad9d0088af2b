"""Events get a client reference: a retried event is stored once.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("events", sa.Column("client_ref", sa.String(64), nullable=True))
    # Rows without a client_ref (NULL) never collide: NULLs are distinct in a
    # unique index on SQLite and PostgreSQL alike.
    op.create_index("uq_events_session_ref", "events", ["session_id", "client_ref"], unique=True)


def downgrade() -> None:
    op.drop_index("uq_events_session_ref", table_name="events")
    with op.batch_alter_table("events") as batch:
        batch.drop_column("client_ref")
