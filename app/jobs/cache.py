"""The result cache: a job whose scenario was simulated before reuses that result.

Same canonical scenario (seed included: ``scenario_hash``), same team, same engine version, signals
not pruned, and an analysis and a report if this job wants them: the result row is copied and
names the same stored signals (content-addressed, ``app.store.blobs``: never a second copy), the
artefacts are copied inside the database (``INSERT ... SELECT``, no blob passes through Python);
the queue then makes the job succeeded at birth, with ``cached_from`` naming the job that ran the
simulation.
"""

from __future__ import annotations

from collections import defaultdict

from sqlalchemy import insert, literal, null, select
from sqlalchemy.orm import Session

from app.store.models import Artefact, Job, Result
from app.store.status import JobStatus

HASHES_PER_QUERY = 500  # scenario hashes in one IN (...) of :func:`candidates`


def _stored(job_team, engine_version: str):
    """The conditions on a job and its result for it to be reused by a job of ``job_team``."""
    # Within the team only: a hit would tell one team what another simulated.
    return (Job.status == JobStatus.SUCCEEDED, Job.team.is_(None) if job_team is None else Job.team == job_team,
            Result.engine_version == engine_version, Result.pruned_at.is_(None))


def candidates(session: Session, jobs: list[Job], engine_version: str) -> list[Job]:
    """The jobs among ``jobs`` (added) whose scenario has a stored result in their team: the
    ones :func:`reuse` may answer, found with one query per team and 500 scenarios instead of
    one per job (a sweep of 9000 members)."""
    by_team: defaultdict[str | None, set[str]] = defaultdict(set)
    for job in jobs:
        by_team[job.team].add(job.input_hash)
    found: set[tuple[str | None, str]] = set()
    for team, team_hashes in by_team.items():
        hashes = sorted(team_hashes)
        for start in range(0, len(hashes), HASHES_PER_QUERY):
            query = (select(Job.input_hash).join(Result, Result.job_id == Job.id)
                     .where(Job.input_hash.in_(hashes[start:start + HASHES_PER_QUERY]), *_stored(team, engine_version))
                     .distinct())
            found.update((team, digest) for (digest,) in session.execute(query))
    return [job for job in jobs if (job.team, job.input_hash) in found]


def reuse(session: Session, job: Job, engine_version: str, now) -> str | None:
    """Copy a stored result to ``job`` (added, not yet committed) if one exists; returns the id
    of the job that ran it (None: nothing reused)."""
    query = (select(Job.id, Job.cached_from).join(Result, Result.job_id == Job.id)
             .where(Job.input_hash == job.input_hash, Job.id != job.id, *_stored(job.team, engine_version))
             .order_by(Job.finished_at, Job.id).limit(1))
    if job.report:
        query = query.where(Job.report.is_(True))
    if job.analysis:
        query = query.where(Job.analysis.is_(True))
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
