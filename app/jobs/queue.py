"""Queue operations on the jobs table; each is one short transaction.

A job moves queued -> running -> succeeded | failed | cancelled.  A worker claims the best queued
job (highest priority, then the lowest fair rank: the owner with the shortest backlog, then oldest) with a single ``UPDATE ... RETURNING`` whose subquery takes
``FOR UPDATE SKIP LOCKED`` on PostgreSQL (SQLite serialises writers anyway, and ignores it).  The
claim carries a lease that heartbeats renew; the rescuer re-queues jobs whose lease expired (a
worker killed, a machine lost) until ``max_attempts``, then fails them with the reason.  Every
state change of a running job checks that the worker still holds it, so a worker that lost its
lease can never complete a job someone else re-ran.
"""

from __future__ import annotations

import hashlib
import json
import uuid
from datetime import datetime, timedelta

from sqlalchemy import func, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker, undefer

from app.jobs import cache
from app.scenario.models import Scenario, canonical_hash
from app.jobs.output import ArtefactData
from app.store import blobs
from app.store.db import transaction, utcnow
from app.store.models import Artefact, Callback, Job, Result
from app.store.status import DEFAULT_MAX_ATTEMPTS, UNFINISHED, JobStatus


class IdempotencyConflict(ValueError):
    """The Idempotency-Key was used before with a different request."""


class NotFound(LookupError):
    """No such job."""


def request_hash(scenario: Scenario, priority: int, tags: list[str], report: bool = True,
                 callback_url: str | None = None) -> str:
    body = json.dumps({"scenario": scenario.canonical_json(), "priority": priority, "tags": sorted(tags),
                       "report": report, "callback_url": callback_url})
    return hashlib.sha256(body.encode()).hexdigest()


def new_job(scenario: Scenario, **fields) -> Job:
    """A queued simulation job (not yet added to a session); ``fields`` as for :func:`_queued`."""
    document = scenario.canonical_json()  # once: the hash is of the same text
    return _queued(document, canonical_hash(document), **fields)


def _queued(document: str, digest_of_input: str, *, priority: int = 0, tags: list[str] = (),
            owner_id: str | None = None, team: str | None = None, fair_rank: int = 0,
            max_attempts: int = DEFAULT_MAX_ATTEMPTS, report: bool = True, analysis: bool = True,
            idempotency_key: str | None = None, digest: str | None = None, sweep_id: str | None = None,
            now: datetime | None = None, kind: str = "simulation", content: bytes | None = None) -> Job:
    """A queued job: ``document`` is the scenario (or an analysis's parameters), ``digest_of_input``
    its content hash, ``digest`` the request hash of an idempotent submission, ``fair_rank`` its
    place in its owner's backlog (:func:`unfinished`)."""
    return Job(id=uuid.uuid4().hex, kind=kind, status=JobStatus.QUEUED, priority=priority, scenario=document,
               scenario_hash=digest_of_input, tags=json.dumps(list(tags)), owner_id=owner_id, team=team,
               fair_rank=fair_rank,
               idempotency_key=idempotency_key, request_hash=digest, attempts=0, max_attempts=max_attempts,
               progress=0.0, cancel_requested=False, created_at=now or utcnow(), report=report,
               analysis=analysis, sweep_id=sweep_id, input=content)


def unfinished(source: sessionmaker[Session] | Session, owner_id: str | None) -> int:
    """Queued and running jobs of ``owner_id``: the per-key quota, and the fair rank of its next job."""
    query = select(func.count()).select_from(Job).where(
        Job.owner_id.is_(None) if owner_id is None else Job.owner_id == owner_id, Job.status.in_(UNFINISHED))
    if isinstance(source, Session):
        return source.scalar(query)
    with source() as session:
        return session.scalar(query)


def add_job(session: Session, job: Job, reuse: bool = True) -> None:
    """Add a new job; with ``reuse``, an identical earlier result makes it succeeded at once."""
    add_jobs(session, [job], reuse)


def add_jobs(session: Session, jobs: list[Job], reuse: bool = True) -> None:
    """Add new jobs in one flush; with ``reuse``, each that has an identical earlier result is
    succeeded at once (the cache is asked once for all: ``cache.candidates``)."""
    session.add_all(jobs)
    session.flush()
    if not reuse:
        return
    from app.engine import ENGINE_VERSION

    for job in cache.candidates(session, jobs, ENGINE_VERSION):
        source = cache.reuse(session, job, ENGINE_VERSION, job.created_at)
        if source is not None:  # born succeeded
            job.status, job.progress, job.started_at, job.finished_at = (
                JobStatus.SUCCEEDED, 1.0, job.created_at, job.created_at)
            job.cached_from = source


def add_callback(session: Session, kind: str, subject_id: str, url: str | None) -> None:
    """Register the completion webhook of a job or sweep in the same transaction (an outbox)."""
    if url:
        session.add(Callback(id=f"msg_{uuid.uuid4().hex}", kind=kind, subject_id=subject_id, url=url,
                             created_at=utcnow(), attempts=0))


def submit(factory: sessionmaker[Session], scenario: Scenario, *, priority: int = 0, tags: list[str] = (),
           owner_id: str | None = None, team: str | None = None, idempotency_key: str | None = None,
           max_attempts: int = DEFAULT_MAX_ATTEMPTS,
           report: bool = True, reuse: bool = True, callback_url: str | None = None) -> tuple[Job, bool]:
    """Queue a job; returns (job, created).  A repeated ``idempotency_key`` of the same owner
    returns the first job if the request is the same, and raises :class:`IdempotencyConflict`
    if it differs.  With ``reuse`` an identical earlier result is reused (``cached_from``)."""
    tags = list(tags)
    digest = request_hash(scenario, priority, tags, report, callback_url)

    def existing(session) -> Job | None:
        if idempotency_key is None:
            return None
        job = session.scalar(select(Job).where(Job.owner_id == owner_id, Job.idempotency_key == idempotency_key))
        if job is not None and job.request_hash != digest:
            raise IdempotencyConflict(f"Idempotency-Key {idempotency_key!r} was used with another request")
        return job

    try:
        with transaction(factory) as session:
            job = existing(session)
            if job is not None:
                return job, False
            job = new_job(scenario, priority=priority, tags=tags, owner_id=owner_id, team=team,
                          fair_rank=unfinished(session, owner_id), max_attempts=max_attempts,
                          report=report, idempotency_key=idempotency_key, digest=digest)
            add_job(session, job, reuse)
            add_callback(session, "job", job.id, callback_url)
        return job, True
    except IntegrityError:
        # Another request with the same key won the race: it is the job.
        with transaction(factory) as session:
            job = existing(session)
        if job is None:
            raise
        return job, False


def submit_analysis(factory: sessionmaker[Session], content: bytes, request, *, owner_id: str | None = None,
                    team: str | None = None, max_attempts: int = DEFAULT_MAX_ATTEMPTS) -> Job:
    """Queue the analysis of an uploaded measurement (``request``: an AnalysisRequest)."""
    from app.jobs.measured import request_json

    parameters = request_json(request)
    with transaction(factory) as session:
        job = _queued(parameters, hashlib.sha256(parameters.encode() + content).hexdigest(), kind="analysis",
                      content=content, owner_id=owner_id, team=team, fair_rank=unfinished(session, owner_id),
                      max_attempts=max_attempts, report=request.report)
        session.add(job)
    return job


def find_idempotent(factory: sessionmaker[Session], owner_id: str | None, idempotency_key: str) -> Job | None:
    with factory() as session:
        return session.scalar(select(Job).where(Job.owner_id == owner_id, Job.idempotency_key == idempotency_key))


def claim(factory: sessionmaker[Session], worker_id: str, lease_seconds: float) -> Job | None:
    """Atomically take the next queued job for ``worker_id``; None when the queue is empty."""
    now = utcnow()
    candidate = (
        select(Job.id).where(Job.status == JobStatus.QUEUED)
        .order_by(Job.priority.desc(), Job.fair_rank, Job.created_at, Job.id).limit(1)
        .with_for_update(skip_locked=True).scalar_subquery()
    )
    with transaction(factory) as session:
        job_id = session.scalar(
            update(Job).where(Job.id == candidate, Job.status == JobStatus.QUEUED)
            .values(status=JobStatus.RUNNING, worker_id=worker_id, attempts=Job.attempts + 1, started_at=now,
                    lease_expires_at=now + timedelta(seconds=lease_seconds), progress=0.0)
            .returning(Job.id)
        )
        return session.get(Job, job_id, options=[undefer(Job.input)]) if job_id else None


def heartbeat(factory: sessionmaker[Session], job_id: str, worker_id: str, progress: float,
              lease_seconds: float) -> bool:
    """Renew the lease and record progress; False when the worker should stop (the job was
    cancelled, or its lease was lost to the rescuer)."""
    with transaction(factory) as session:
        cancel = session.scalar(
            update(Job).where(Job.id == job_id, Job.worker_id == worker_id, Job.status == JobStatus.RUNNING)
            .values(progress=progress, lease_expires_at=utcnow() + timedelta(seconds=lease_seconds))
            .returning(Job.cancel_requested)
        )
    return cancel is False


def rescue_expired(factory: sessionmaker[Session]) -> tuple[int, int]:
    """Re-queue running jobs whose lease expired, or fail those out of attempts.

    Returns (re-queued, failed).
    """
    now = utcnow()
    expired = (Job.status == JobStatus.RUNNING) & (Job.lease_expires_at < now)
    with transaction(factory) as session:
        # A job whose cancellation was pending is cancelled, not re-run.
        session.execute(update(Job).where(expired, Job.cancel_requested.is_(True))
                        .values(status=JobStatus.CANCELLED, finished_at=now, worker_id=None,
                                error="cancelled while running (its worker stopped answering)"))
        failed = session.execute(
            update(Job).where(expired, Job.attempts >= Job.max_attempts)
            .values(status=JobStatus.FAILED, finished_at=now, worker_id=None,
                    error="the worker stopped answering (lease expired) on every attempt")
        ).rowcount
        requeued = session.execute(
            update(Job).where(expired, Job.attempts < Job.max_attempts)
            .values(status=JobStatus.QUEUED, worker_id=None, lease_expires_at=None, progress=0.0)
        ).rowcount
    return requeued, failed


def _finish(session: Session, job_id: str, worker_id: str, status: str, error: str | None = None) -> bool:
    return session.scalar(
        update(Job).where(Job.id == job_id, Job.worker_id == worker_id, Job.status == JobStatus.RUNNING)
        .values(status=status, finished_at=utcnow(), lease_expires_at=None, error=error,
                progress=1.0 if status == JobStatus.SUCCEEDED else Job.progress)
        .returning(Job.id)
    ) is not None


def complete(factory: sessionmaker[Session], job_id: str, worker_id: str, *, summary: dict, signals: bytes,
             sample_rate: float, engine_version: str, artefacts: list[ArtefactData] = ()) -> bool:
    """Store the result and artefacts and mark the job succeeded, all in one transaction.

    False (and nothing stored) if the worker no longer holds the job.
    """
    try:
        with transaction(factory) as session:
            if not _finish(session, job_id, worker_id, JobStatus.SUCCEEDED):
                raise _LostJob
            _store_result(session, job_id, summary, signals, sample_rate, engine_version, artefacts)
    except _LostJob:
        return False
    return True


class _LostJob(Exception):
    """Raised inside a transaction to roll it back: the worker no longer holds the job."""


def _store_result(session, job_id, summary, signals, sample_rate, engine_version, artefacts) -> None:
    now = utcnow()
    session.add(Result(job_id=job_id, summary=json.dumps(summary), signals_digest=blobs.put(session, signals),
                       sample_rate=sample_rate, engine_version=engine_version, created_at=now))
    for a in artefacts:
        session.add(Artefact(job_id=job_id, name=a.name, media_type=a.media_type, content=a.content,
                             etag=hashlib.sha256(a.content).hexdigest(), created_at=now))


def fail(factory: sessionmaker[Session], job_id: str, worker_id: str, error: str) -> bool:
    """Mark a running job failed with ``error``; False if the worker no longer holds it."""
    with transaction(factory) as session:
        return _finish(session, job_id, worker_id, JobStatus.FAILED, error)


def release(factory: sessionmaker[Session], job_id: str, worker_id: str) -> bool:
    """Hand a running job back to the queue (the worker is shutting down); the attempt does not count.
    A job whose cancellation is pending is cancelled instead."""
    with transaction(factory) as session:
        held = (Job.id == job_id) & (Job.worker_id == worker_id) & (Job.status == JobStatus.RUNNING)
        if session.scalar(update(Job).where(held, Job.cancel_requested.is_(True))
                          .values(status=JobStatus.CANCELLED, finished_at=utcnow(), error="cancelled while running")
                          .returning(Job.id)):
            return True
        return session.scalar(
            update(Job).where(held)
            .values(status=JobStatus.QUEUED, worker_id=None, lease_expires_at=None, progress=0.0,
                    attempts=Job.attempts - 1)
            .returning(Job.id)
        ) is not None


def mark_cancelled(factory: sessionmaker[Session], job_id: str, worker_id: str) -> bool:
    """The worker stopped a job whose cancellation was requested."""
    with transaction(factory) as session:
        return _finish(session, job_id, worker_id, JobStatus.CANCELLED, "cancelled while running")


def cancel_where(session: Session, selected) -> None:
    """Cancel the queued jobs that ``selected`` (a condition on Job) picks at once, and ask the
    workers of the running ones to stop.  Finished jobs are left as they are."""
    # Conditional updates: a job claimed or finished meanwhile is never overwritten.
    session.execute(update(Job).where(selected, Job.status == JobStatus.QUEUED)
                    .values(status=JobStatus.CANCELLED, finished_at=utcnow()))
    session.execute(update(Job).where(selected, Job.status == JobStatus.RUNNING).values(cancel_requested=True))


def cancel(factory: sessionmaker[Session], job_id: str) -> Job:
    """Cancel one job (:func:`cancel_where`); returns it.  Raises :class:`NotFound`."""
    with transaction(factory) as session:
        cancel_where(session, Job.id == job_id)
        job = session.get(Job, job_id, populate_existing=True)
        if job is None:
            raise NotFound(job_id)
        return job


def get(factory: sessionmaker[Session], job_id: str) -> Job:
    with factory() as session:
        job = session.get(Job, job_id)
        if job is None:
            raise NotFound(job_id)
        return job
