"""The result cache: a job whose scenario was simulated before reuses that result.

Same canonical scenario (seed included: ``scenario_hash``), same team, same engine version, signals
not and a report if this job wants one: the result row is copied and names the same stored
signals (content-addressed, ``app.store.blobs``: never a second copy), the artefacts are copied inside
the database (``INSERT ... SELECT``, no blob passes through Python); the queue then makes the job
succeeded at birth, with ``cached_from`` naming the job that ran the simulation.
"""

from __future__ import annotations

from sqlalchemy import insert, literal, null, select
from sqlalchemy.orm import Session

from app.store.models import Artefact, Job, Result
from app.store.status import JobStatus


def reuse(session: Session, job: Job, engine_version: str, now) -> str | None:
    """Copy a stored result to ``job`` (added, not yet committed) if one exists; returns the id
    of the job that ran it (None: nothing reused)."""
    query = (select(Job.id, Job.cached_from).join(Result, Result.job_id == Job.id)
             .where(Job.scenario_hash == job.scenario_hash, Job.status == JobStatus.SUCCEEDED, Job.id != job.id,
                    # Within the team only: a hit would tell one team what another simulated.
                    Job.team.is_(None) if job.team is None else Job.team == job.team,
                    Result.engine_version == engine_version, Result.pruned_at.is_(None))
             .order_by(Job.finished_at, Job.id).limit(1))
    if job.report:
        query = query.where(Job.report.is_(True))
    source = session.execute(query).first()
    if source is None:
        return None
    session.execute(insert(Result).from_select(
        ["job_id", "summary", "signals_digest", "sample_rate", "engine_version", "created_at", "pruned_at"],
        select(literal(job.id), Result.summary, Result.signals_digest, Result.sample_rate, Result.engine_version,
               literal(now), null()).where(Result.job_id == source.id)))
    if job.report:
        session.execute(insert(Artefact).from_select(
            ["job_id", "name", "media_type", "content", "etag", "created_at"],
            select(literal(job.id), Artefact.name, Artefact.media_type, Artefact.content, Artefact.etag,
                   literal(now)).where(Artefact.job_id == source.id)))
    return source.cached_from or source.id
