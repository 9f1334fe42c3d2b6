"""Sending completion webhooks: a loop in every worker supervisor, never in a worker.

A callback is due once its job has finished (succeeded, failed or cancelled) or every member of its
sweep has. A sender takes a lease on it (so two hosts never send the same one at once), POSTs
``{"type": "job.finished" | "sweep.finished", "timestamp": ..., "data": <the job or sweep view>}``
signed per Standard Webhooks, and records the outcome: delivered on a 2xx, else retried after
``retry_seconds * 2**attempts`` (at most an hour) until MAX_ATTEMPTS.  The webhook-id is fixed per
callback, so a receiver can drop the rare duplicate (a sender that died after the POST).
"""

from __future__ import annotations

import json
import logging
import time
from datetime import timedelta

import httpx
from sqlalchemy import and_, exists, not_, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.store.db import DATABASE_UNAVAILABLE, make_engine, session_factory, transaction, utcnow
from app.store.models import Callback, Job
from app.store.status import FINISHED, UNFINISHED
from app.sweeps import service
from app.views import JobView, SweepView
from app.webhooks.signing import sign

log = logging.getLogger("bench.webhooks")
MAX_ATTEMPTS = 12
LEASE = timedelta(seconds=60)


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


def deliver_due(factory: sessionmaker[Session], client: httpx.Client, secret: str, retry_seconds: float,
                limit: int = 20) -> int:
    """Send the callbacks due now; returns how many were delivered."""
    now = utcnow()
    with factory() as session:
        due = list(session.scalars(select(Callback).where(_due(now)).order_by(Callback.created_at).limit(limit)))
    delivered = 0
    for callback in due:
        if not _claim(factory, callback.id, now):
            continue  # another host took it
        body = json.dumps(_payload(factory, callback)).encode()
        timestamp = int(time.time())
        headers = {"content-type": "application/json", "webhook-id": callback.id,
                   "webhook-timestamp": str(timestamp), "webhook-signature": sign(secret, callback.id, timestamp, body)}
        try:
            response = client.post(callback.url, content=body, headers=headers)
            error = None if 200 <= response.status_code < 300 else f"HTTP {response.status_code}"
        except httpx.HTTPError as exc:
            error = f"{exc.__class__.__name__}: {exc}"
        attempts = callback.attempts + 1
        finished = utcnow()
        values = {"attempts": attempts, "lease_until": None, "last_error": error}
        if error is None:
            values["delivered_at"] = finished
            delivered += 1
        elif attempts >= MAX_ATTEMPTS:
            values["gave_up_at"] = finished
        else:
            values["next_attempt_at"] = finished + timedelta(seconds=min(retry_seconds * 2 ** (attempts - 1), 3600))
        with transaction(factory) as session:
            session.execute(update(Callback).where(Callback.id == callback.id).values(**values))
        log.info("webhook %s to %s: %s", callback.id, callback.url, error or "delivered",
                 extra={"callback_id": callback.id, "subject_id": callback.subject_id, "attempts": attempts})
    return delivered


def sender_loop(database_url: str, secret: str, retry_seconds: float, stopping, interval: float = 0.5) -> None:
    """Deliver due callbacks until ``stopping()``; database outages are waited out."""
    factory = session_factory(make_engine(database_url))
    with httpx.Client(timeout=10, follow_redirects=False) as client:
        while not stopping():
            try:
                deliver_due(factory, client, secret, retry_seconds)
            except DATABASE_UNAVAILABLE as exc:
                log.warning("webhooks: database unavailable (%s)", str(exc).splitlines()[0][:200])
            time.sleep(interval)
