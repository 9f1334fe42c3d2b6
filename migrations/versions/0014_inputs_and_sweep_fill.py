"""Uploads counted and dropped once their job has finished; a large sweep filled, its report rendered, by jobs.

Revision ID: 0014
Revises: 0013

``jobs.input_bytes`` is the size of the upload a job still holds (NULL: none), what a team's
upload quota (BENCH_MAX_TEAM_UPLOAD_BYTES) and ``bench_storage_bytes`` count without reading
the uploads.  A job's upload is needed only until it has finished (its result holds what was
read of it), so the queue drops it then; here the uploads of the jobs stored before that have
finished are dropped, and the rest counted.

``sweeps.fill_job_id`` is the job that inserts a large sweep's members in bounded batches (the
``sweep_fill`` kind), NULL for a sweep inserted whole when it was created; ``report_job_id``
the job that rendered (or renders) its report once (``sweep_report``), NULL until it is asked for.
"""

import sqlalchemy as sa
from alembic import op

revision = "0014"
down_revision = "0013"
branch_labels = None
depends_on = None

FINISHED = ("succeeded", "failed", "cancelled")


def upgrade() -> None:
    op.add_column("jobs", sa.Column("input_bytes", sa.BigInteger(), nullable=True))
    op.add_column("sweeps", sa.Column("fill_job_id", sa.String(32), nullable=True))
    op.add_column("sweeps", sa.Column("report_job_id", sa.String(32), nullable=True))
    jobs = sa.table("jobs", sa.column("status"), sa.column("input", sa.LargeBinary), sa.column("input_bytes"))
    connection = op.get_bind()
    connection.execute(sa.update(jobs).where(jobs.c.status.in_(FINISHED), jobs.c.input.is_not(None))
                       .values(input=None))
    connection.execute(sa.update(jobs).where(jobs.c.input.is_not(None))
                       .values(input_bytes=sa.func.length(jobs.c.input)))


def downgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE sweeps DROP COLUMN report_job_id")
        op.execute("ALTER TABLE sweeps DROP COLUMN fill_job_id")
        op.execute("ALTER TABLE jobs DROP COLUMN input_bytes")
    else:
        op.drop_column("sweeps", "report_job_id")
        op.drop_column("sweeps", "fill_job_id")
        op.drop_column("jobs", "input_bytes")
