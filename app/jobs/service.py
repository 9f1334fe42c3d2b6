"""Jobs as the API and the datasets read them: filters on indexed columns, pages with a cursor."""

from __future__ import annotations

import base64
import json
from dataclasses import dataclass
from datetime import datetime
from typing import Literal

from sqlalchemy import Select, select
from sqlalchemy.orm import Session, sessionmaker

from app.store.models import Job
from app.store.status import JobStatus

DefectLabel = Literal["outer", "inner", "ball", "none", "mixed"]


class InvalidCursor(ValueError):
    """A cursor this API did not return."""


@dataclass(frozen=True)
class JobFilters:
    """Which jobs: by tag, by the location of a simulation's defects (``jobs.defect``: outer,
    inner, ball; none for a healthy bearing; mixed for defects at several locations), by catalog
    bearing (``jobs.bearing``, the canonical designation)."""

    tag: str | None = None
    defect: DefectLabel | None = None
    bearing: str | None = None

    def apply(self, query: Select) -> Select:
        if self.defect:
            query = query.where(Job.defect == self.defect)
        if self.bearing:
            query = query.where(Job.bearing == self.bearing)
        if self.tag:
            # Tags are a JSON list: matched as the quoted string, literally (no LIKE wildcards).
            query = query.where(Job.tags.contains(json.dumps(self.tag), autoescape=True))
        return query


def encode_cursor(job: Job) -> str:
    return base64.urlsafe_b64encode(f"{job.created_at.isoformat()}|{job.id}".encode()).decode()


def decode_cursor(cursor: str) -> tuple[datetime, str]:
    try:
        created, last_id = base64.urlsafe_b64decode(cursor.encode()).decode().split("|")
        return datetime.fromisoformat(created), last_id
    except (ValueError, UnicodeDecodeError):
        raise InvalidCursor("not a cursor this API returned") from None


def page(factory: sessionmaker[Session], visible, filters: JobFilters, status: JobStatus | str | None,
         limit: int, cursor: str | None) -> tuple[list[Job], str | None]:
    """Up to ``limit`` jobs that ``visible`` (a condition on Job: the caller's team) and the
    filters select, newest first, after ``cursor``; and the cursor of the next page (None: last).
    Raises :class:`InvalidCursor`."""
    query = filters.apply(select(Job).where(visible).order_by(Job.created_at.desc(), Job.id.desc()))
    if status:
        query = query.where(Job.status == status)
    if cursor:
        created_at, last_id = decode_cursor(cursor)
        query = query.where((Job.created_at < created_at) | ((Job.created_at == created_at) & (Job.id < last_id)))
    with factory() as session:
        jobs = list(session.scalars(query.limit(limit + 1)))
    more = len(jobs) > limit
    jobs = jobs[:limit]
    return jobs, encode_cursor(jobs[-1]) if more else None
