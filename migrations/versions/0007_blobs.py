"""Signals stored once by content: a ``blobs`` table named by ``results.signals_digest``, so that
identical results (the result cache) share one copy instead of each holding its own.

Revision ID: 0007
Revises: 0006
"""

import hashlib
from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table("blobs",
                    sa.Column("digest", sa.String(64), primary_key=True),
                    sa.Column("content", sa.LargeBinary(), nullable=False),
                    sa.Column("size", sa.BigInteger(), nullable=False),
                    sa.Column("created_at", sa.DateTime(), nullable=False))
    with op.batch_alter_table("results") as batch:
        batch.add_column(sa.Column("signals_digest", sa.String(64), nullable=True))
    connection = op.get_bind()
    now = datetime.now(UTC).replace(tzinfo=None)
    rows = connection.execute(sa.text("SELECT job_id FROM results WHERE signals IS NOT NULL")).scalars().all()
    for job_id in rows:  # one blob in memory at a time
        content = connection.execute(sa.text("SELECT signals FROM results WHERE job_id = :j"), {"j": job_id}).scalar()
        digest = hashlib.sha256(content).hexdigest()
        if connection.execute(sa.text("SELECT 1 FROM blobs WHERE digest = :d"), {"d": digest}).first() is None:
            connection.execute(sa.text("INSERT INTO blobs (digest, content, size, created_at) VALUES (:d, :c, :s, :t)"),
                               {"d": digest, "c": content, "s": len(content), "t": now})
        connection.execute(sa.text("UPDATE results SET signals_digest = :d WHERE job_id = :j"), {"d": digest, "j": job_id})
    with op.batch_alter_table("results") as batch:
        batch.drop_column("signals")
        batch.create_foreign_key("fk_results_signals_digest", "blobs", ["signals_digest"], ["digest"])
        batch.create_index("ix_results_signals_digest", ["signals_digest"])


def downgrade() -> None:
    with op.batch_alter_table("results") as batch:
        batch.add_column(sa.Column("signals", sa.LargeBinary(), nullable=True))
    op.execute("UPDATE results SET signals = (SELECT content FROM blobs WHERE blobs.digest = results.signals_digest)")
    with op.batch_alter_table("results") as batch:
        batch.drop_index("ix_results_signals_digest")
        batch.drop_constraint("fk_results_signals_digest", type_="foreignkey")
        batch.drop_column("signals_digest")
    op.drop_table("blobs")
