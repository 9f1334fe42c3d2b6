"""How an idle worker waits for work without writing to the database.

On PostgreSQL the worker LISTENs on ``queue.WAKE_CHANNEL``; an insert NOTIFYs it when its
transaction commits (``queue.notify``), so a new job is claimed within milliseconds, and the wait
ends after ``POLL_SECONDS`` anyway: a job scheduled for later (a retry's back-off) or a
notification lost with a connection is found by the next read.  On SQLite (one machine) the
worker sleeps ``IDLE_SLEEP`` between two reads (``queue.has_claimable``), which take no write
lock: an idle worker never begins a write transaction.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from sqlalchemy.engine import make_url

from app.jobs.queue import WAKE_CHANNEL

log = logging.getLogger("bench.worker")
IDLE_SLEEP = 0.05  # s between two reads on SQLite: the latency floor of a job
POLL_SECONDS = 1.0  # s: the longest a PostgreSQL worker waits without reading


class Wakeup:
    """``wait(stopping)`` returns when a job may be claimable (or it is time to look again)."""

    def __init__(self, database_url: str):
        self._conninfo: str | None = None
        self._connection: Any = None  # a psycopg.Connection, imported only on PostgreSQL
        url = make_url(database_url)
        if url.get_backend_name() == "postgresql":
            self._conninfo = url.set(drivername="postgresql").render_as_string(hide_password=False)

    def listen(self) -> None:
        """Start listening (PostgreSQL), if not yet: a NOTIFY committed from now on ends a wait."""
        if self._conninfo is not None and (self._connection is None or self._connection.closed):
            import psycopg

            self._connection = psycopg.connect(self._conninfo, autocommit=True)
            self._connection.execute(f"LISTEN {WAKE_CHANNEL}")

    def wait(self) -> None:
        if self._conninfo is None:
            time.sleep(IDLE_SLEEP)
            return
        try:
            self.listen()
            for _ in self._connection.notifies(timeout=POLL_SECONDS, stop_after=1):
                pass
        except Exception as exc:  # the database is away: the claim's own retry waits for it
            log.debug("wake-up listener: %s", exc)
            self.close()
            time.sleep(IDLE_SLEEP)

    def close(self) -> None:
        if self._connection is not None:
            try:
                self._connection.close()
            except Exception:
                pass
            self._connection = None
