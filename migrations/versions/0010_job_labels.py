"""Job filters on indexed columns: ``jobs.bearing`` and ``jobs.defect``, filled at insert.

Revision ID: 0010
Revises: 0009

A listing or a dataset filtered by defect location or bearing matched substrings of the stored
arguments (a scan of every job's JSON); these columns hold the same facts, set when a job is
queued (``kinds.JobKind.labels``) and here, once, for the jobs stored before.  ``defect`` is
the location of every defect of a simulation (outer, inner or ball), ``none`` without defects,
``mixed`` with defects at more than one location; NULL for kinds without a simulated truth.
"""

import json

import sqlalchemy as sa
from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None

BATCH = 1000


def _labels(args: str) -> tuple[str | None, str]:
    scenario = json.loads(args)
    locations = {d.get("location") for d in scenario.get("defects", [])}
    defect = "none" if not locations else (locations.pop() if len(locations) == 1 else "mixed")
    return (scenario.get("bearing") or {}).get("designation"), defect


def upgrade() -> None:
    op.add_column("jobs", sa.Column("bearing", sa.String(50), nullable=True))
    op.add_column("jobs", sa.Column("defect", sa.String(16), nullable=True))
    connection = op.get_bind()
    jobs = sa.table("jobs", sa.column("id"), sa.column("kind"), sa.column("args"), sa.column("bearing"),
                    sa.column("defect"))
    last = ""
    while True:
        rows = connection.execute(sa.select(jobs.c.id, jobs.c.args).where(jobs.c.kind == "simulation", jobs.c.id > last)
                                  .order_by(jobs.c.id).limit(BATCH)).all()
        if not rows:
            break
        for job_id, args in rows:
            bearing, defect = _labels(args)
            connection.execute(sa.update(jobs).where(jobs.c.id == job_id).values(bearing=bearing, defect=defect))
        last = rows[-1][0]
    op.create_index("ix_jobs_bearing", "jobs", ["bearing", "created_at"])
    op.create_index("ix_jobs_defect", "jobs", ["defect", "created_at"])


def downgrade() -> None:
    op.drop_index("ix_jobs_defect", table_name="jobs")
    op.drop_index("ix_jobs_bearing", table_name="jobs")
    if op.get_bind().dialect.name == "sqlite":
        op.execute("ALTER TABLE jobs DROP COLUMN defect")
        op.execute("ALTER TABLE jobs DROP COLUMN bearing")
    else:
        op.drop_column("jobs", "defect")
        op.drop_column("jobs", "bearing")
