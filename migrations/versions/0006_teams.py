"""Teams and fair claiming: a key belongs to a team, can be revoked or expire; jobs and sweeps
carry their team; jobs carry their owner's fair rank.

Revision ID: 0006
Revises: 0005
"""

import sqlalchemy as sa
from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("api_keys") as batch:
        batch.add_column(sa.Column("team", sa.String(100), nullable=False, server_default="default"))
        batch.add_column(sa.Column("revoked_at", sa.DateTime(), nullable=True))
        batch.add_column(sa.Column("expires_at", sa.DateTime(), nullable=True))
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("team", sa.String(100), nullable=True))
        batch.add_column(sa.Column("fair_rank", sa.Integer(), nullable=False, server_default="0"))
        batch.drop_index("ix_jobs_claim")
        batch.create_index("ix_jobs_claim", ["status", "priority", "fair_rank", "created_at"])
        batch.create_index("ix_jobs_team", ["team", "created_at"])
    with op.batch_alter_table("sweeps") as batch:
        batch.add_column(sa.Column("team", sa.String(100), nullable=True))
    # What existed belongs to the team of its key (every key is in "default" now); the local
    # user's (no key) stays without a team, visible to admins only.
    for table in ("jobs", "sweeps"):
        op.execute(f"UPDATE {table} SET team = 'default' WHERE owner_id IS NOT NULL")


def downgrade() -> None:
    with op.batch_alter_table("sweeps") as batch:
        batch.drop_column("team")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_team")
        batch.drop_index("ix_jobs_claim")
        batch.create_index("ix_jobs_claim", ["status", "priority", "created_at"])
        batch.drop_column("fair_rank")
        batch.drop_column("team")
    with op.batch_alter_table("api_keys") as batch:
        batch.drop_column("expires_at")
        batch.drop_column("revoked_at")
        batch.drop_column("team")
