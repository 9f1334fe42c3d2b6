"""Whether a simulation job analyses its result (``jobs.analysis``): a dataset sweep may skip it.

Revision ID: 0008
Revises: 0007

A plain ALTER TABLE both ways (a constant default; SQLite's own DROP COLUMN, 3.35 and later):
nothing to recreate, where a batch would copy the whole table.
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
