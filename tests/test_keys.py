"""API keys on real databases (a SQLite file, then PostgreSQL): names unique within a team, held by
the database itself; the rules every path that makes or revokes a key goes through; the migration
of stored keys whose names were repeated.  The CLI against a real server: tests/test_security.py."""

from datetime import timedelta

import pytest
from sqlalchemy import text
from sqlalchemy.exc import IntegrityError

from app.auth.keys import KeyNotFound, KeyRefused, create_key, find_key, list_keys, revoke_key
from app.store.db import make_engine, session_factory, utcnow
from app.store.migrate import downgrade, upgrade


def test_a_name_picks_one_key_of_one_team(factory):
    (a, secret_a), (b, secret_b) = create_key(factory, "dup", team="lab-a"), create_key(factory, "dup", team="lab-b")
    with pytest.raises(KeyRefused, match="already has a key named 'dup'") as refused:
        create_key(factory, "dup", team="lab-a")
    assert refused.value.field == "name"
    assert revoke_key(factory, "dup", team="lab-a").id == a.id
    assert find_key(factory, secret_a) is None and find_key(factory, secret_b) is not None  # lab-b's stays valid
    with pytest.raises(KeyNotFound):
        revoke_key(factory, "dup")  # the default team has none of that name
    with pytest.raises(KeyNotFound):
        revoke_key(factory, b.id, team="lab-a")  # an id with a team: the key must be of that team
    assert revoke_key(factory, b.id).team == "lab-b"  # by id, in any team
    with pytest.raises(KeyNotFound):
        revoke_key(factory, b.id)  # once only
    again, _ = create_key(factory, "dup", team="lab-a")  # a revoked key gives its name up
    assert [k.name for k in list_keys(factory)].count("dup") == 3 and again.revoked_at is None


@pytest.mark.parametrize("name, field, message", [
    ("", "name", "empty or blank"), ("   ", "name", "empty or blank"), ("a\x1b[2Jb", "name", "non-printing"),
    ("line\nbreak", "name", "non-printing"), ("rtl\u202eevil", "name", "non-printing"), ("x" * 101, "name", "at most"),
    (" alice", "name", "spaces"), ("0123456789abcdef0123456789abcdef", "name", "key id"),
])
def test_names_that_cannot_be_printed_or_typed_back_are_refused(factory, name, field, message):
    with pytest.raises(KeyRefused, match=message) as refused:
        create_key(factory, name)
    assert refused.value.field == field
    assert list_keys(factory) == []


def test_a_key_born_expired_or_of_a_malformed_team_is_refused(factory):
    for expires in (utcnow() - timedelta(days=1), utcnow()):
        with pytest.raises(KeyRefused, match="not in the future") as refused:
            create_key(factory, "late", expires_at=expires)
        assert refused.value.field == "expires"
    with pytest.raises(KeyRefused, match="team name") as refused:
        create_key(factory, "x", team="a b")
    assert refused.value.field == "team" and list_keys(factory) == []
    key, _ = create_key(factory, "soon", expires_at=utcnow() + timedelta(minutes=5))
    assert key.expires_at > utcnow()


def test_the_database_refuses_a_second_unrevoked_name_in_a_team(factory, database_url):
    create_key(factory, "ops", team="lab")
    engine = make_engine(database_url)
    insert = text("INSERT INTO api_keys (id, name, key_hash, admin, created_at, team, revoked_at) "
                  "VALUES (:id, 'ops', :hash, false, :now, 'lab', :revoked)")
    with pytest.raises(IntegrityError), engine.begin() as connection:  # behind create_key's back: still refused
        connection.execute(insert, {"id": "b" * 32, "hash": "b" * 64, "now": utcnow(), "revoked": None})
    with engine.begin() as connection:  # a revoked one may share the name
        connection.execute(insert, {"id": "c" * 32, "hash": "c" * 64, "now": utcnow(), "revoked": utcnow()})
    engine.dispose()


def test_the_migration_renames_repeated_names_within_a_team_oldest_first(database_url):
    upgrade(database_url, "0011")
    engine = make_engine(database_url)
    now = utcnow()
    # id: (team, name, minutes after now, revoked)
    stored = {"k1": ("lab", "dup", 0, False), "k2": ("lab", "dup", 2, False), "k3": ("lab", "dup", 1, False),
              "k4": ("lab", "dup~2", 5, True), "k5": ("lab", "dup", 3, True), "k6": ("other", "dup", 9, False),
              "k7": ("lab", "solo", 0, False)}
    with engine.begin() as connection:
        for key_id, (team, name, minutes, revoked) in stored.items():
            created = now + timedelta(minutes=minutes)
            connection.execute(text("INSERT INTO api_keys (id, name, key_hash, admin, created_at, team, revoked_at) "
                                    "VALUES (:id, :name, :hash, false, :created, :team, :revoked)"),
                               {"id": key_id, "name": name, "hash": key_id * 16, "created": created, "team": team,
                                "revoked": created if revoked else None})
    engine.dispose()
    upgrade(database_url)
    engine = make_engine(database_url)
    factory = session_factory(engine)
    names = {k.id: (k.team, k.name, k.revoked_at is not None) for k in list_keys(factory)}
    # The oldest unrevoked "dup" of lab keeps its name; then k3 (older) and k2, skipping "dup~2",
    # which a revoked key of lab holds; revoked keys and other teams are left as they were.
    assert names == {"k1": ("lab", "dup", False), "k3": ("lab", "dup~3", False), "k2": ("lab", "dup~4", False),
                     "k4": ("lab", "dup~2", True), "k5": ("lab", "dup", True), "k6": ("other", "dup", False),
                     "k7": ("lab", "solo", False)}
    assert revoke_key(factory, "dup", team="lab").id == "k1"
    engine.dispose()
    downgrade(database_url, "0011")  # the index goes; the names stay
    engine = make_engine(database_url)
    with engine.connect() as connection:
        assert connection.execute(text("SELECT name FROM api_keys WHERE id = 'k2'")).scalar() == "dup~4"
    engine.dispose()
