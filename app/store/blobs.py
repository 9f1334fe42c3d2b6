"""Content-addressed bytes (the ``blobs`` table): stored once however many results share them."""

from __future__ import annotations

import hashlib

from sqlalchemy import delete, exists, func, select
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from app.store.db import utcnow
from app.store.models import Blob, Result


def put(session: Session, content: bytes) -> str:
    """Store ``content`` unless it is stored already (two workers may race: the second insert is a
    no-op); returns its digest."""
    digest = hashlib.sha256(content).hexdigest()
    dialect = postgresql if session.get_bind().dialect.name == "postgresql" else sqlite
    session.execute(dialect.insert(Blob).values(digest=digest, content=content, size=len(content),
                                                created_at=utcnow()).on_conflict_do_nothing(index_elements=["digest"]))
    return digest


def signals_of(session: Session, job_id: str) -> bytes | None:
    """The signals file of a job's result (None: no result, or pruned)."""
    return session.scalar(select(Blob.content).join(Result, Result.signals_digest == Blob.digest)
                          .where(Result.job_id == job_id))


def signals_bytes(session: Session, job_ids: list[str]) -> int:
    """What the stored signals of these jobs' results take, bytes: a shared copy counted for every
    job that names it, as an export reads it once per job."""
    total = 0
    for start in range(0, len(job_ids), 500):  # within any database's limit of bound parameters
        total += session.scalar(select(func.coalesce(func.sum(Blob.size), 0))
                                .join(Result, Result.signals_digest == Blob.digest)
                                .where(Result.job_id.in_(job_ids[start:start + 500]))) or 0
    return total


def unreferenced():
    """The condition on Blob of a blob no result names any more."""
    return ~exists().where(Result.signals_digest == Blob.digest)


def delete_unreferenced(session: Session) -> None:
    session.execute(delete(Blob).where(unreferenced()))
