"""Webhook deliveries as a declared state machine: ``callbacks.status`` and the sender that holds one.

Revision ID: 0011
Revises: 0010

A delivery was pending, being sent, delivered or given up according to which of four timestamps
were set; it now has a status (pending, sending, delivered, gave_up) that changes through the
same guarded primitive as a job's, and ``sender_id``, the sender whose lease it is (an outcome is
recorded only by the sender that still holds it).  Stored rows are filled from their timestamps;
one whose lease was held when the senders stopped is pending again.  The statuses are checked by
the database as the jobs' are (migration 0009): a CHECK on PostgreSQL, triggers on SQLite.
"""

import sqlalchemy as sa
from alembic import op

revision = "0011"
down_revision = "0010"
branch_labels = None
depends_on = None

STATUSES = ("pending", "sending", "delivered", "gave_up")
CHECK = "status IN (" + ", ".join(f"'{s}'" for s in STATUSES) + ")"


def upgrade() -> None:
    op.add_column("callbacks", sa.Column("status", sa.String(16), nullable=False, server_default="pending"))
    op.add_column("callbacks", sa.Column("sender_id", sa.String(64), nullable=True))
    op.execute("UPDATE callbacks SET status = CASE WHEN delivered_at IS NOT NULL THEN 'delivered' "
               "WHEN gave_up_at IS NOT NULL THEN 'gave_up' ELSE 'pending' END, lease_until = NULL")
    op.drop_index("ix_callbacks_pending", table_name="callbacks")
    op.create_index("ix_callbacks_due", "callbacks", ["status", "next_attempt_at"])
    if op.get_bind().dialect.name == "sqlite":
        for event in ("INSERT", "UPDATE OF status"):
            name = "ck_callbacks_status_insert" if event == "INSERT" else "ck_callbacks_status_update"
            op.execute(f"CREATE TRIGGER {name} BEFORE {event} ON callbacks WHEN NOT (NEW.{CHECK}) "
                       "BEGIN SELECT RAISE(ABORT, 'CHECK constraint failed: ck_callbacks_status'); END")
    else:
        op.create_check_constraint("ck_callbacks_status", "callbacks", CHECK)


def downgrade() -> None:
    if op.get_bind().dialect.name == "sqlite":
        op.execute("DROP TRIGGER ck_callbacks_status_insert")
        op.execute("DROP TRIGGER ck_callbacks_status_update")
    else:
        op.drop_constraint("ck_callbacks_status", "callbacks", type_="check")
    op.drop_index("ix_callbacks_due", table_name="callbacks")
    op.create_index("ix_callbacks_pending", "callbacks", ["delivered_at", "next_attempt_at"])
    op.drop_column("callbacks", "sender_id")
    op.drop_column("callbacks", "status")
