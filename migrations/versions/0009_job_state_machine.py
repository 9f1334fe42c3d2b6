"""The queue as a declared state machine: statuses checked by the database, a job's arguments
named for what they are, and a time before which a retried job is not claimed.

Revision ID: 0009
Revises: 0008

- ``jobs.scenario`` -> ``jobs.args`` (a simulation's scenario, an analysis's parameters: each
  kind's arguments), ``jobs.scenario_hash`` -> ``jobs.input_hash``: plain RENAME COLUMN on both
  databases (SQLite 3.25 and later), nothing copied.
- ``jobs.scheduled_at``: a job retried after a transient error waits until then.
- The status column holds one of the five statuses: a CHECK constraint on PostgreSQL; on SQLite,
  which cannot add a constraint to a table without recreating it, two triggers that abort an
  INSERT or UPDATE with any other value (the same refusal, without copying the table).

The statuses are written out here, not imported: a migration states the schema of its time.
"""

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None

STATUSES = ("queued", "running", "succeeded", "failed", "cancelled")
CHECK = "status IN (" + ", ".join(f"'{s}'" for s in STATUSES) + ")"


def upgrade() -> None:
    op.execute("ALTER TABLE jobs RENAME COLUMN scenario TO args")
    op.execute("ALTER TABLE jobs RENAME COLUMN scenario_hash TO input_hash")
    op.drop_index("ix_jobs_scenario_hash", table_name="jobs")
    op.create_index("ix_jobs_input_hash", "jobs", ["input_hash"])
    op.add_column("jobs", sa.Column("scheduled_at", sa.DateTime(), nullable=True))
    if op.get_bind().dialect.name == "sqlite":
        for event in ("INSERT", "UPDATE OF status"):
            name = "ck_jobs_status_insert" if event == "INSERT" else "ck_jobs_status_update"
            op.execute(f"CREATE TRIGGER {name} BEFORE {event} ON jobs WHEN NOT (NEW.{CHECK}) "
                       "BEGIN SELECT RAISE(ABORT, 'CHECK constraint failed: ck_jobs_status'); END")
    else:
        op.create_check_constraint("ck_jobs_status", "jobs", CHECK)


def downgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        op.execute("DROP TRIGGER ck_jobs_status_insert")
        op.execute("DROP TRIGGER ck_jobs_status_update")
        op.execute("ALTER TABLE jobs DROP COLUMN scheduled_at")
    else:
        op.drop_constraint("ck_jobs_status", "jobs", type_="check")
        op.drop_column("jobs", "scheduled_at")
    op.execute("ALTER TABLE jobs RENAME COLUMN input_hash TO scenario_hash")
    op.execute("ALTER TABLE jobs RENAME COLUMN args TO scenario")
    op.drop_index("ix_jobs_input_hash", table_name="jobs")
    op.create_index("ix_jobs_scenario_hash", "jobs", ["scenario_hash"])
