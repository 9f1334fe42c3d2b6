"""Retention: delete the bulky part of old results (signals and artefacts), keep the record.

The job row and its summary (provenance, characteristic frequencies, metrics, diagnosis) stay, so
a dataset's index outlives its signals; the signals and report routes answer 410 Gone afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta

from sqlalchemy import delete, func, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.store import blobs
from app.store.db import transaction, utcnow
from app.store.models import Artefact, Blob, Job, Result


@dataclass(frozen=True)
class PruneReport:
    results: int  # results whose signals and artefacts were deleted
    bytes: int  # stored bytes freed (signals and artefacts)
    cutoff: datetime


def prune(factory: sessionmaker[Session], older_than_days: float, dry_run: bool = False) -> PruneReport:
    """Delete signals and artefacts of jobs finished more than ``older_than_days`` days ago."""
    if older_than_days <= 0:
        raise ValueError(f"older_than_days must be positive, not {older_than_days}")
    cutoff = utcnow() - timedelta(days=older_than_days)
    old = select(Job.id).where(Job.finished_at < cutoff).scalar_subquery()
    with transaction(factory) as session:
        targets = Result.job_id.in_(old) & Result.pruned_at.is_(None)
        count = session.scalar(select(func.count()).select_from(Result).where(targets))
        # Signals shared with a result that stays are not freed: count the blobs no other result names.
        kept = select(Result.signals_digest).where(~targets, Result.signals_digest.is_not(None))
        freed = Blob.digest.in_(select(Result.signals_digest).where(targets)) & Blob.digest.not_in(kept)
        signal_bytes = session.scalar(select(func.coalesce(func.sum(Blob.size), 0)).where(freed))
        artefact_bytes = session.scalar(select(func.coalesce(func.sum(func.length(Artefact.content)), 0))
                                        .where(Artefact.job_id.in_(old)))
        if not dry_run:
            session.execute(delete(Artefact).where(Artefact.job_id.in_(old)))
            session.execute(update(Result).where(targets).values(signals_digest=None, pruned_at=utcnow()))
            blobs.delete_unreferenced(session)
    return PruneReport(results=count, bytes=int(signal_bytes) + int(artefact_bytes), cutoff=cutoff)
