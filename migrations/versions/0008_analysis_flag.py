"""Whether a simulation job analyses its result (``jobs.analysis``): a dataset sweep may skip it.

Revision ID: 0008
Revises: 0007

Plain ALTER TABLE, not a batch: on SQLite a batch recreates ``jobs`` (for an expression default,
or to drop a column), and dropping the old table deletes every result through the foreign keys'
ON DELETE CASCADE.  A constant default and SQLite's own DROP COLUMN (3.35 and later) keep it.
"""

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("analysis", sa.Boolean(), nullable=False, server_default="1"))


def downgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE jobs DROP COLUMN analysis")
    else:
        op.drop_column("jobs", "analysis")
