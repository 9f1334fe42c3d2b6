"""Bring a database to the head of the migrations (``bench migrate``; the server calls it too)."""

import fcntl
from contextlib import contextmanager
from pathlib import Path

from alembic import command
from alembic.config import Config
from sqlalchemy.engine import make_url

ROOT = Path(__file__).resolve().parent.parent.parent


def alembic_config(url: str) -> Config:
    config = Config(str(ROOT / "alembic.ini"))
    config.set_main_option("script_location", str(ROOT / "migrations"))
    config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


@contextmanager
def _one_at_a_time(url: str):
    """On a SQLite file, hold an exclusive lock on ``<file>.migrate.lock`` while migrating.

    The migration's BEGIN IMMEDIATE alone was not enough: with four processes migrating a new
    file together, one in a few ran a migration another had already applied ("table sweeps
    already exists"; tests/test_queue.py failed 3 runs in 11, on this tree and on the one before
    it).  The file lock serialises the whole upgrade, version check included.  PostgreSQL has its
    advisory lock (migrations/env.py)."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite" or not parsed.database or parsed.database == ":memory:":
        yield
        return
    lock = Path(parsed.database).with_name(Path(parsed.database).name + ".migrate.lock")
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def upgrade(url: str, revision: str = "head") -> None:
    with _one_at_a_time(url):
        command.upgrade(alembic_config(url), revision)


def downgrade(url: str, revision: str = "base") -> None:
    with _one_at_a_time(url):
        command.downgrade(alembic_config(url), revision)
