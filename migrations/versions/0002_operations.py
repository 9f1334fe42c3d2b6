"""Operations: the worker registry, pruned results, idempotency of the keyless local user.

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "workers",
        sa.Column("id", sa.String(200), primary_key=True),
        sa.Column("host", sa.String(200), nullable=False),
        sa.Column("pid", sa.Integer(), nullable=False),
        sa.Column("started_at", sa.DateTime(), nullable=False),
        sa.Column("last_seen_at", sa.DateTime(), nullable=False),
        sa.Column("stopped_at", sa.DateTime(), nullable=True),
        sa.Column("jobs_done", sa.Integer(), nullable=False),
        sa.Column("current_job_id", sa.String(32), nullable=True),
    )
    op.create_index("ix_workers_last_seen_at", "workers", ["last_seen_at"])
    with op.batch_alter_table("results") as batch:
        batch.alter_column("signals", existing_type=sa.LargeBinary(), nullable=True)
        batch.add_column(sa.Column("pruned_at", sa.DateTime(), nullable=True))
    null_owner = sa.text("owner_id IS NULL")
    op.create_index("uq_jobs_local_idempotency", "jobs", ["idempotency_key"], unique=True,
                    sqlite_where=null_owner, postgresql_where=null_owner)


def downgrade() -> None:
    op.drop_index("uq_jobs_local_idempotency", table_name="jobs")
    op.execute("DELETE FROM results WHERE signals IS NULL")  # pruned results cannot go back
    with op.batch_alter_table("results") as batch:
        batch.drop_column("pruned_at")
        batch.alter_column("signals", existing_type=sa.LargeBinary(), nullable=False)
    op.drop_index("ix_workers_last_seen_at", table_name="workers")
    op.drop_table("workers")
