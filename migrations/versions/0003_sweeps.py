"""Sweeps and their members; per-job report switch and result-cache provenance.

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "sweeps",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("request", sa.Text(), nullable=False),
        sa.Column("owner_id", sa.String(32), sa.ForeignKey("api_keys.id"), nullable=True),
        sa.Column("members", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
    )
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("report", sa.Boolean(), nullable=False, server_default=sa.true()))
        batch.add_column(sa.Column("cached_from", sa.String(32), nullable=True))
        batch.add_column(sa.Column("sweep_id", sa.String(32), nullable=True))
        batch.create_foreign_key("fk_jobs_sweep_id", "sweeps", ["sweep_id"], ["id"])
        batch.create_index("ix_jobs_sweep_id", ["sweep_id"])
    op.create_table(
        "sweep_members",
        sa.Column("job_id", sa.String(32), sa.ForeignKey("jobs.id", ondelete="CASCADE"), primary_key=True),
        sa.Column("sweep_id", sa.String(32), sa.ForeignKey("sweeps.id", ondelete="CASCADE"), nullable=False),
        sa.Column("member", sa.Integer(), nullable=False),
        sa.Column("repetition", sa.Integer(), nullable=False),
        sa.Column("values", sa.Text(), nullable=False),
    )
    op.create_index("ix_sweep_members_sweep", "sweep_members", ["sweep_id", "member", "repetition"])


def downgrade() -> None:
    op.drop_index("ix_sweep_members_sweep", table_name="sweep_members")
    op.drop_table("sweep_members")
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_sweep_id")
        batch.drop_constraint("fk_jobs_sweep_id", type_="foreignkey")
        batch.drop_column("sweep_id")
        batch.drop_column("cached_from")
        batch.drop_column("report")
    op.drop_table("sweeps")
