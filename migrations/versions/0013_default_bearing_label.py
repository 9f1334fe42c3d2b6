"""The default bearing labelled: ``jobs.bearing = 'paper'`` for stored simulations without a designation.

Revision ID: 0013
Revises: 0012

A scenario without ``bearing.designation`` simulates the default bearing, which is the paper's
(``Bearing``'s defaults are its geometry), but migration 0010 and the insert labelled it NULL, so
``GET /v1/jobs?bearing=paper`` and the datasets missed it.  Jobs are now labelled at insert by
``kinds.bearing_label``: the designation if the scenario gives one, else ``paper`` where the
geometry (balls, ball and pitch diameters, contact angle) is the paper's, else NULL (a geometry of
its own).  This revision labels the stored simulations alike; the paper's geometry is written out
here, not imported, so that the revision keeps its meaning whatever the catalog becomes.  The
downgrade takes the label off those without a designation again.
"""

import json

import sqlalchemy as sa
from alembic import op

revision = "0013"
down_revision = "0012"
branch_labels = None
depends_on = None

BATCH = 1000
# The paper's bearing (Ruan, Li, Guehmann 2021, Table 1) and the scenario's defaults.
PAPER = {"n_balls": 9, "ball_diameter": 0.00794, "pitch_diameter": 0.03932, "contact_angle_deg": 0.0}


def _undesignated(args: str) -> bool:
    """Whether a stored scenario gives no bearing designation."""
    return (json.loads(args).get("bearing") or {}).get("designation") is None


def _is_paper(args: str) -> bool:
    """Whether a stored scenario simulates the paper's bearing without naming it (absent fields: the defaults)."""
    bearing = json.loads(args).get("bearing") or {}
    return bearing.get("designation") is None and all(bearing.get(k, v) == v for k, v in PAPER.items())


def _relabel(where, label: str | None, test) -> None:
    """Set ``bearing = label`` on the stored simulations that ``where`` selects and whose arguments pass ``test``,
    a batch at a time."""
    connection = op.get_bind()
    jobs = sa.table("jobs", sa.column("id"), sa.column("kind"), sa.column("args"), sa.column("bearing"))
    last = ""
    while True:
        rows = connection.execute(sa.select(jobs.c.id, jobs.c.args)
                                  .where(jobs.c.kind == "simulation", where(jobs), jobs.c.id > last)
                                  .order_by(jobs.c.id).limit(BATCH)).all()
        if not rows:
            break
        chosen = [job_id for job_id, args in rows if test(args)]
        if chosen:
            connection.execute(sa.update(jobs).where(jobs.c.id.in_(chosen)).values(bearing=label))
        last = rows[-1][0]


def upgrade() -> None:
    _relabel(lambda jobs: jobs.c.bearing.is_(None), "paper", _is_paper)


def downgrade() -> None:
    _relabel(lambda jobs: jobs.c.bearing == "paper", None, _undesignated)
