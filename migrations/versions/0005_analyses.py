"""Measured-signal analyses as jobs: the job's kind and its uploaded input.

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("kind", sa.String(16), nullable=False, server_default="simulation"))
        batch.add_column(sa.Column("input", sa.LargeBinary(), nullable=True))


def downgrade() -> None:
    op.execute("DELETE FROM jobs WHERE kind <> 'simulation'")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("input")
        batch.drop_column("kind")
