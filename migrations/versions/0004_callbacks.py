"""Completion webhooks of jobs and sweeps (an outbox table).

Revision ID: 0004
Revises: 0003
"""

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "callbacks",
        sa.Column("id", sa.String(40), primary_key=True),
        sa.Column("kind", sa.String(8), nullable=False),
        sa.Column("subject_id", sa.String(32), nullable=False),
        sa.Column("url", sa.String(2000), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("attempts", sa.Integer(), nullable=False),
        sa.Column("next_attempt_at", sa.DateTime(), nullable=True),
        sa.Column("lease_until", sa.DateTime(), nullable=True),
        sa.Column("delivered_at", sa.DateTime(), nullable=True),
        sa.Column("gave_up_at", sa.DateTime(), nullable=True),
        sa.Column("last_error", sa.Text(), nullable=True),
    )
    op.create_index("ix_callbacks_pending", "callbacks", ["delivered_at", "next_attempt_at"])
    op.create_index("ix_callbacks_subject_id", "callbacks", ["subject_id"])


def downgrade() -> None:
    op.drop_index("ix_callbacks_subject_id", table_name="callbacks")
    op.drop_index("ix_callbacks_pending", table_name="callbacks")
    op.drop_table("callbacks")
