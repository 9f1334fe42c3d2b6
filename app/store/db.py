"""Database engine and write transactions, SQLite and PostgreSQL alike.

SQLite: WAL journal, a busy timeout, foreign keys, and every write transaction (``transaction()``)
begun with ``BEGIN IMMEDIATE``: a deferred transaction that reads first and writes later fails with
"database is locked" the moment another writer holds the lock, whatever the timeout.  Reads begin
a deferred transaction: in WAL mode they neither wait for the writer nor hold it up (with
``BEGIN IMMEDIATE`` for reads too, every status request queued behind every write).
"""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import InterfaceError, OperationalError
from sqlalchemy.orm import Session, sessionmaker

log = logging.getLogger("bench.store")
BUSY_TIMEOUT_MS = 30_000
# What a lost or restarting database raises (SQLite's "database is locked" included): worth a retry.
DATABASE_UNAVAILABLE = (OperationalError, InterfaceError)
WRITE = {"bench_write": True}  # execution option of a connection that will write
# Connections kept open: the API's thread pool (40 threads) would otherwise open and close overflow
# connections by the hundred per second under load (and on SQLite re-run the PRAGMAs each time).
POOL = {"pool_size": 20, "max_overflow": 20}
WAL_LIMIT_BYTES = 64 << 20


def make_engine(url: str) -> Engine:
    """An engine for ``url``; a SQLite file's folder is created if missing."""
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        # No pool_pre_ping (a round trip per checkout, 12 % of a status request): after a server
        # restart the first statement on a dead connection fails (503 / a worker retry), and that
        # failure invalidates every older connection of the pool at once.
        return create_engine(url, **POOL)
    in_memory = not parsed.database or parsed.database == ":memory:"
    if parsed.database and not in_memory:
        Path(parsed.database).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(url, connect_args={"timeout": BUSY_TIMEOUT_MS / 1000, "isolation_level": None},
                           **({} if in_memory else POOL))

    @event.listens_for(engine, "connect")
    def _configure(dbapi_connection, _record):
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA busy_timeout={BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute("PRAGMA synchronous=NORMAL")
        # After a checkpoint the write-ahead log is cut back to this: a burst of large uploads
        # would otherwise leave a log of gigabytes on disk for good.
        cursor.execute(f"PRAGMA journal_size_limit={WAL_LIMIT_BYTES}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _begin(connection):
        # The driver's own transaction handling is off (isolation_level=None); begin here.
        writes = connection.get_execution_options().get("bench_write", False)
        connection.exec_driver_sql("BEGIN IMMEDIATE" if writes else "BEGIN")

    return engine


def checkpoint(factory: sessionmaker[Session]) -> None:
    """Copy a SQLite database's write-ahead log into it and truncate the log (nothing elsewhere):
    after a prune, and now and then, so that deleted data gives its disk back to new data."""
    with factory() as session:
        if session.get_bind().dialect.name == "sqlite":
            session.connection().exec_driver_sql("PRAGMA wal_checkpoint(TRUNCATE)")


def session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)


@contextmanager
def transaction(factory: sessionmaker[Session]):
    """A session for writing, whose work commits on success and rolls back on any error."""
    with factory() as session, session.begin():
        session.connection(execution_options=WRITE)  # before the first statement: BEGIN IMMEDIATE
        yield session


def utcnow() -> datetime:
    """Naive UTC: what the database stores on SQLite and PostgreSQL alike."""
    return datetime.now(UTC).replace(tzinfo=None)


def persist(call, what: str, give_up=lambda: False, max_delay: float = 5.0):
    """``call()``, retried with back-off while the database is unavailable (or until ``give_up()``)."""
    delay = 0.1
    while True:
        try:
            return call()
        except DATABASE_UNAVAILABLE as exc:
            if give_up():
                raise
            log.warning("%s: database unavailable (%s); retrying in %.1f s", what,
                        str(exc).splitlines()[0][:200], delay, extra={"operation": what})
            time.sleep(delay)
            delay = min(2 * delay, max_delay)
