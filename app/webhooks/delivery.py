"""Sending completion webhooks: a loop in every worker supervisor, never in a worker.

A callback is due once its job has finished (succeeded, failed or cancelled) or every member of its
sweep has. A sender takes a lease on it (so two hosts never send the same one at once), POSTs
``{"type": "job.finished" | "sweep.finished", "timestamp": ..., "data": <the job or sweep view>}``
signed per Standard Webhooks, and records the outcome: delivered on a 2xx, else retried after
``retry_seconds * 2**attempts`` (at most an hour) until MAX_ATTEMPTS.  Each delivery connects only to
the public address it checked (:mod:`app.webhooks.addresses`), ends within DEADLINE_SECONDS, and
reads a few bytes of the answer; deliveries run in parallel, one at a time per destination.  The webhook-id is fixed per
callback, so a receiver can drop the rare duplicate (a sender that died after the POST).
"""

from __future__ import annotations

import json
import logging
import time
from concurrent.futures import Future, ThreadPoolExecutor
from datetime import timedelta
from urllib.parse import urlsplit

import httpx
from sqlalchemy import and_, exists, not_, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.store.db import DATABASE_UNAVAILABLE, make_engine, session_factory, transaction, utcnow
from app.store.models import Callback, Job
from app.store.status import FINISHED, UNFINISHED
from app.sweeps import service
from app.views import JobView, SweepView
from app.webhooks.addresses import CheckedTransport
from app.webhooks.signing import sign

log = logging.getLogger("bench.webhooks")
MAX_ATTEMPTS = 12
DEADLINE_SECONDS = 10.0  # a whole delivery: connect, send, answer
LEASE = timedelta(seconds=60)  # longer than a delivery's deadline: a send never outlives its claim
MAX_ANSWER_BYTES = 4096
PARALLEL = 8  # deliveries at once, each to another destination


def _due(now):
    job_done = exists().where(Job.id == Callback.subject_id, Job.status.in_(FINISHED))
    sweep_unfinished = exists().where(Job.sweep_id == Callback.subject_id, Job.status.in_(UNFINISHED))
    return and_(Callback.delivered_at.is_(None), Callback.gave_up_at.is_(None),
                or_(Callback.next_attempt_at.is_(None), Callback.next_attempt_at <= now),
                or_(Callback.lease_until.is_(None), Callback.lease_until < now),
                or_(and_(Callback.kind == "job", job_done), and_(Callback.kind == "sweep", not_(sweep_unfinished))))


def _claim(factory, callback_id: str, now) -> bool:
    with transaction(factory) as session:
        return session.scalar(update(Callback).where(Callback.id == callback_id, _due(now))
                              .values(lease_until=now + LEASE).returning(Callback.id)) is not None


def _payload(factory, callback: Callback) -> dict:
    if callback.kind == "job":
        with factory() as session:
            data = JobView.of(session.get(Job, callback.subject_id)).model_dump(mode="json")
    else:
        data = SweepView.of(service.get(factory, callback.subject_id)).model_dump(mode="json")
    return {"type": f"{callback.kind}.finished", "timestamp": utcnow().isoformat() + "Z", "data": data}


def deliveries(factory: sessionmaker[Session], kind: str, subject_id: str) -> list[Callback]:
    """The callbacks of a job or sweep, oldest first: what the caller may see of their delivery."""
    with factory() as session:
        return list(session.scalars(select(Callback).where(Callback.kind == kind, Callback.subject_id == subject_id)
                                    .order_by(Callback.created_at)))


def destination(url: str) -> str:
    """scheme://host:port: deliveries to one destination go one at a time."""
    parts = urlsplit(url)
    return f"{parts.scheme}://{parts.hostname}:{parts.port or ''}"


def deliver(factory: sessionmaker[Session], callback: Callback, secret: str, retry_seconds: float,
            allow_private: bool = False) -> bool:
    """POST one claimed callback within DEADLINE_SECONDS, reading at most MAX_ANSWER_BYTES of the
    answer, and record the outcome; True if delivered."""
    body = json.dumps(_payload(factory, callback)).encode()
    timestamp = int(time.time())
    headers = {"content-type": "application/json", "webhook-id": callback.id,
               "webhook-timestamp": str(timestamp), "webhook-signature": sign(secret, callback.id, timestamp, body)}
    try:
        with httpx.Client(transport=CheckedTransport(DEADLINE_SECONDS, allow_private), timeout=DEADLINE_SECONDS,
                          follow_redirects=False) as client, \
                client.stream("POST", callback.url, content=body, headers=headers) as response:
            read = 0
            for chunk in response.iter_raw():  # the answer is not used: a few bytes, then hang up
                read += len(chunk)
                if read >= MAX_ANSWER_BYTES:
                    break
            error = None if 200 <= response.status_code < 300 else f"HTTP {response.status_code}"
    except httpx.HTTPError as exc:
        error = f"{exc.__class__.__name__}: {exc}"[:500]
    attempts = callback.attempts + 1
    finished = utcnow()
    values: dict[str, object] = {"attempts": attempts, "lease_until": None, "last_error": error}
    if error is None:
        values["delivered_at"] = finished
    elif attempts >= MAX_ATTEMPTS:
        values["gave_up_at"] = finished
    else:
        values["next_attempt_at"] = finished + timedelta(seconds=min(retry_seconds * 2 ** (attempts - 1), 3600))
    with transaction(factory) as session:
        session.execute(update(Callback).where(Callback.id == callback.id).values(**values))
    log.info("webhook %s to %s: %s", callback.id, callback.url, error or "delivered",
             extra={"callback_id": callback.id, "subject_id": callback.subject_id, "attempts": attempts})
    return error is None


def sender_loop(database_url: str, secret: str, retry_seconds: float, stopping, interval: float = 0.2,
                allow_private: bool = False) -> None:
    """Deliver due callbacks until ``stopping()``: up to PARALLEL at once, one at a time per
    destination, so that a slow receiver holds up its own callbacks only.  Database outages are
    waited out."""
    factory = session_factory(make_engine(database_url))
    busy: dict[str, Future] = {}
    with ThreadPoolExecutor(PARALLEL, thread_name_prefix="webhook") as pool:
        while not stopping():
            busy = {d: f for d, f in busy.items() if not f.done()}
            try:
                now = utcnow()
                with factory() as session:
                    due = list(session.scalars(select(Callback).where(_due(now)).order_by(Callback.created_at)
                                               .limit(100)))
                for callback in due:
                    where = destination(callback.url)
                    if where in busy or len(busy) >= PARALLEL or not _claim(factory, callback.id, now):
                        continue  # its destination is busy, every sender is, or another host took it
                    busy[where] = pool.submit(deliver, factory, callback, secret, retry_seconds, allow_private)
            except DATABASE_UNAVAILABLE as exc:
                log.warning("webhooks: database unavailable (%s)", str(exc).splitlines()[0][:200])
            time.sleep(interval)
