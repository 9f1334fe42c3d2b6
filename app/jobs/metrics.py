"""Service metrics in the Prometheus text exposition format (``GET /metrics``).

Everything is read from the shared database at scrape time, so one scrape of any API instance sees
the whole lab: queue depth by status, the age of the oldest queued job, durations of finished jobs
as a histogram, and every registered worker with the age of its last heartbeat.
"""

from __future__ import annotations

from sqlalchemy import case, extract, func, select
from sqlalchemy.orm import Session, sessionmaker

from app import __version__
from app.jobs.registry import worker_state
from app.store.db import utcnow
from app.store.models import Artefact, Blob, Job, Result, Worker
from app.store.status import JobStatus

DURATION_BUCKETS = (0.5, 1, 2, 5, 10, 30, 60, 120, 300, 600, 1800, 3600)  # s


def _seconds(later, earlier, dialect: str):
    """``later - earlier`` in seconds, in the database's own date arithmetic."""
    if dialect == "sqlite":
        return (func.julianday(later) - func.julianday(earlier)) * 86400.0
    return extract("epoch", later - earlier)


def _escape(value: str) -> str:
    return value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")


def _labels(**labels) -> str:
    return "{" + ",".join(f'{k}="{_escape(str(v))}"' for k, v in labels.items()) + "}" if labels else ""


class _Exposition:
    def __init__(self):
        self.lines: list[str] = []

    def family(self, name: str, kind: str, help_text: str) -> None:
        self.lines += [f"# HELP {name} {help_text}", f"# TYPE {name} {kind}"]

    def sample(self, name: str, value: float, **labels) -> None:
        self.lines.append(f"{name}{_labels(**labels)} {float(value):.6g}")

    def text(self) -> str:
        return "\n".join(self.lines) + "\n"


def collect(factory: sessionmaker[Session], lease_seconds: float) -> str:
    """The metrics text; a worker not seen for ``lease_seconds`` counts as silent."""
    out = _Exposition()
    now = utcnow()
    with factory() as session:
        dialect = session.get_bind().dialect.name
        counts = dict(session.execute(select(Job.status, func.count()).group_by(Job.status)).all())
        oldest = session.scalar(select(func.min(Job.created_at)).where(Job.status == JobStatus.QUEUED))
        duration = _seconds(Job.finished_at, Job.started_at, dialect)
        finished = Job.status.in_((JobStatus.SUCCEEDED, JobStatus.FAILED)) & Job.started_at.is_not(None)
        histogram = session.execute(
            select(Job.status, func.count(), func.coalesce(func.sum(duration), 0.0),
                   *[func.sum(case((duration <= b, 1), else_=0)) for b in DURATION_BUCKETS])
            .where(finished).group_by(Job.status)).all()
        workers = list(session.scalars(select(Worker).where(Worker.stopped_at.is_(None)).order_by(Worker.id)))
        # Per team: each stored signals file once however many of its results name it, and the artefacts.
        named = select(Job.team, Blob.digest, Blob.size).join(Result, Result.job_id == Job.id) \
            .join(Blob, Blob.digest == Result.signals_digest).distinct().subquery()
        storage = dict(session.execute(select(named.c.team, func.sum(named.c.size)).group_by(named.c.team)).all())
        for team, size in session.execute(select(Job.team, func.sum(func.length(Artefact.content)))
                                          .join(Artefact, Artefact.job_id == Job.id).group_by(Job.team)).all():
            storage[team] = storage.get(team, 0) + (size or 0)
        for team, size in session.execute(select(Job.team, func.sum(Job.input_bytes)).group_by(Job.team)).all():
            storage[team] = storage.get(team, 0) + (size or 0)

    out.family("bench_info", "gauge", "Version of the service answering the scrape.")
    out.sample("bench_info", 1, version=__version__)
    out.family("bench_jobs", "gauge", "Jobs in the database by status.")
    for status in JobStatus:
        out.sample("bench_jobs", counts.get(status, 0), status=status.value)
    out.family("bench_oldest_queued_job_age_seconds", "gauge", "Time the oldest queued job has waited, s (0: none).")
    out.sample("bench_oldest_queued_job_age_seconds", (now - oldest).total_seconds() if oldest else 0.0)

    out.family("bench_storage_bytes", "gauge", "Stored signals, artefacts and the uploads of unfinished jobs by "
               "team (signals shared by cached results counted once; team \"\": the local user's).")
    for team, size in sorted(storage.items(), key=lambda item: item[0] or ""):
        out.sample("bench_storage_bytes", size or 0, team=team or "")

    out.family("bench_job_duration_seconds", "histogram", "Run time of finished jobs (claim to finish), s.")
    for status, count, total, *buckets in histogram:
        for bound, below in zip(DURATION_BUCKETS, buckets):
            out.sample("bench_job_duration_seconds_bucket", below or 0, status=status, le=f"{bound:g}")
        out.sample("bench_job_duration_seconds_bucket", count, status=status, le="+Inf")
        out.sample("bench_job_duration_seconds_sum", total or 0.0, status=status)
        out.sample("bench_job_duration_seconds_count", count, status=status)

    ages = {w.id: (now - w.last_seen_at).total_seconds() for w in workers}
    states = {"busy": 0, "idle": 0, "silent": 0}
    for w in workers:
        states[worker_state(w, now, lease_seconds)] += 1
    out.family("bench_workers", "gauge", f"Registered, not stopped workers: busy, idle, or silent (no heartbeat "
                                         f"for {lease_seconds:g} s).")
    for state, n in states.items():
        out.sample("bench_workers", n, state=state)
    out.family("bench_worker_heartbeat_age_seconds", "gauge", "Time since each worker's last heartbeat, s.")
    for w in workers:
        out.sample("bench_worker_heartbeat_age_seconds", ages[w.id], worker=w.id, host=w.host)
    out.family("bench_worker_jobs_done", "gauge", "Jobs each worker process has finished since it started.")
    for w in workers:
        out.sample("bench_worker_jobs_done", w.jobs_done, worker=w.id, host=w.host)
    return out.text()
