"""Key names unique within a team: ``uq_api_keys_team_name`` on the unrevoked keys.

Revision ID: 0012
Revises: 0011

Names were not unique, in a team or across teams, and ``bench keys revoke NAME`` revoked every
key of that name in every team.  A key is now revoked by its id or by its name within one team,
which needs the name to pick one key there: a unique index on (team, name) over the keys not
revoked (a revoked key gives its name up, so a team can name the key that replaces it alike; a
partial index on SQLite and PostgreSQL alike).

Stored duplicates: within a team, of the unrevoked keys sharing a name, the oldest (by
``created_at``, then id) keeps it and each later one is renamed ``<name>~2``, ``<name>~3``, ...
in that order, skipping any name the team already uses (revoked keys' included), so the result
depends on the stored rows only.  Nothing else changes: the keys stay valid, with their secrets,
and ``bench keys list`` shows the new names.  Names stored before with control characters are
left as they are (``keys list`` prints them escaped; revoke such a key by its id).  The downgrade
drops the index and leaves the names as they are.
"""

import sqlalchemy as sa
from alembic import op

revision = "0012"
down_revision = "0011"
branch_labels = None
depends_on = None

NAME_LENGTH = 200  # api_keys.name


def renamed(name: str, taken: set[str]) -> str:
    """The first ``<name>~n`` (n = 2, 3, ...) not in ``taken``, within the column's length."""
    n = 2
    while True:
        suffix = f"~{n}"
        candidate = name[:NAME_LENGTH - len(suffix)] + suffix
        if candidate not in taken:
            return candidate
        n += 1


def upgrade() -> None:
    connection = op.get_bind()
    keys = sa.table("api_keys", sa.column("id"), sa.column("name"), sa.column("team"), sa.column("created_at"),
                    sa.column("revoked_at"))
    rows = connection.execute(sa.select(keys.c.id, keys.c.team, keys.c.name, keys.c.revoked_at)
                              .order_by(keys.c.team, keys.c.name, keys.c.created_at, keys.c.id)).all()
    taken: dict[str, set[str]] = {}
    for _, team, name, _ in rows:
        taken.setdefault(team, set()).add(name)
    seen: set[tuple[str, str]] = set()
    for key_id, team, name, revoked_at in rows:  # in (team, name, age) order: the oldest comes first
        if revoked_at is not None:
            continue
        if (team, name) not in seen:
            seen.add((team, name))
            continue
        new = renamed(name, taken[team])
        taken[team].add(new)
        connection.execute(sa.update(keys).where(keys.c.id == key_id).values(name=new))
    op.create_index("uq_api_keys_team_name", "api_keys", ["team", "name"], unique=True,
                    sqlite_where=sa.text("revoked_at IS NULL"), postgresql_where=sa.text("revoked_at IS NULL"))


def downgrade() -> None:
    op.drop_index("uq_api_keys_team_name", table_name="api_keys")
