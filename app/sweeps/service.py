"""Sweeps in the database: create one (every member validated first, then all its jobs in one
transaction), follow it, cancel it, list its members, and read stored jobs as dataset rows."""

from __future__ import annotations

import json
import uuid
from dataclasses import dataclass

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session, sessionmaker

from app import signals
from app.jobs import queue
from app.scenario.limits import ScenarioLimits
from app.scenario.models import Scenario
from app.store import blobs
from app.store.db import transaction, utcnow
from app.store.models import Job, Result, Sweep, SweepMember
from app.store.status import FINISHED, JobStatus
from app.sweeps.dataset import DatasetError, labels
from app.sweeps.models import SweepRequest, expand


def create(factory: sessionmaker[Session], request: SweepRequest, *, owner_id: str | None, max_members: int,
           limits: ScenarioLimits, team: str | None = None,
           max_attempts: int) -> Sweep:
    """Expand and validate ``request``, then queue every member; raises SweepInvalid (nothing queued)."""
    members = expand(request, max_members, limits)
    now = utcnow()
    sweep = Sweep(id=uuid.uuid4().hex, name=request.name, request=request.model_dump_json(), owner_id=owner_id,
                  team=team, members=len(members), created_at=now)
    with transaction(factory) as session:
        session.add(sweep)
        session.flush()
        backlog = queue.unfinished(session, owner_id)
        jobs = [queue.new("simulation", m.scenario, priority=request.priority, tags=request.tags, owner_id=owner_id,
                              team=team, fair_rank=rank, max_attempts=max_attempts, report=request.report,
                              analysis=request.analysis, sweep_id=sweep.id, now=now)
                for rank, m in enumerate(members, start=backlog)]
        queue.add_jobs(session, jobs, reuse=True)
        session.add_all([SweepMember(job_id=job.id, sweep_id=sweep.id, member=m.index, repetition=m.repetition,
                                     values=json.dumps(m.values)) for job, m in zip(jobs, members)])
        queue.add_callback(session, "sweep", sweep.id, request.callback_url)
        queue.notify(session)
    return sweep


@dataclass(frozen=True)
class SweepStatus:
    sweep: Sweep
    counts: dict[str, int]  # jobs by status
    progress: float  # mean progress of the members, 0..1
    cached: int  # members answered from the result cache

    @property
    def status(self) -> str:
        """running until every member has finished; then succeeded, failed (any member failed) or
        cancelled (any cancelled, none failed)."""
        if sum(self.counts.get(s, 0) for s in FINISHED) < self.sweep.members:
            everyone_waits = self.counts.get(JobStatus.QUEUED, 0) == self.sweep.members
            return JobStatus.QUEUED if everyone_waits else JobStatus.RUNNING
        if self.counts.get(JobStatus.FAILED):
            return JobStatus.FAILED
        return JobStatus.CANCELLED if self.counts.get(JobStatus.CANCELLED) else JobStatus.SUCCEEDED


def get(factory: sessionmaker[Session], sweep_id: str) -> SweepStatus:
    with factory() as session:
        sweep = session.get(Sweep, sweep_id)
        if sweep is None:
            raise queue.NotFound(sweep_id)
        counts = dict(session.execute(select(Job.status, func.count()).where(Job.sweep_id == sweep_id)
                                      .group_by(Job.status)).all())
        progress, cached = session.execute(select(func.coalesce(func.avg(Job.progress), 0.0),
                                                  func.count(Job.cached_from)).where(Job.sweep_id == sweep_id)).one()
    return SweepStatus(sweep, counts, float(progress), int(cached))


def cancel(factory: sessionmaker[Session], sweep_id: str) -> None:
    """Cancel every queued member at once and ask the workers of running ones to stop."""
    get(factory, sweep_id)  # NotFound
    with transaction(factory) as session:
        queue.cancel_where(session, Job.sweep_id == sweep_id)


def members(factory: sessionmaker[Session], sweep_id: str, status: str | None = None) -> list[tuple[SweepMember, Job]]:
    """The members with their jobs, in design order."""
    query = (select(SweepMember, Job).join(Job, Job.id == SweepMember.job_id).where(SweepMember.sweep_id == sweep_id)
             .order_by(SweepMember.member, SweepMember.repetition))
    if status:
        query = query.where(Job.status == status)
    with factory() as session:
        return [(m, j) for m, j in session.execute(query).all()]


def matching_simulations(factory: sessionmaker[Session], visible, filters, limit: int) -> list[Job]:
    """The succeeded simulations that ``visible`` (the caller's team) and ``filters``
    (:class:`app.jobs.service.JobFilters`) select, oldest first, at most ``limit + 1`` (one more
    than the caller takes says there are too many)."""
    query = filters.apply(select(Job).where(Job.status == JobStatus.SUCCEEDED, Job.kind == "simulation", visible)
                          .order_by(Job.created_at, Job.id))
    with factory() as session:
        return list(session.scalars(query.limit(limit + 1)))


def outcomes(factory: sessionmaker[Session], sweep_id: str) -> list:
    """Every member's outcome for the sweep report: values, the defect simulated, the analysis
    (one query: the summaries are small, the signals are not read)."""
    from app.reports.sweep import MemberOutcome

    query = (select(SweepMember, Job.args, Job.status, Result.summary)
             .join(Job, Job.id == SweepMember.job_id).outerjoin(Result, Result.job_id == Job.id)
             .where(SweepMember.sweep_id == sweep_id).order_by(SweepMember.member, SweepMember.repetition))
    with factory() as session:
        rows = session.execute(query).all()
    found = []
    for m, scenario, status, summary in rows:
        defects = json.loads(scenario)["defects"]
        found.append(MemberOutcome(m.member, m.repetition, json.loads(m.values),
                                   defects[0]["location"] if defects else "none", status,
                                   json.loads(summary).get("analysis") if summary else None))
    return found


def report_details(status: SweepStatus) -> tuple[list[tuple[str, str]], set[str]]:
    """The rows of the sweep report's table, and the parameters swept on a log scale."""
    request = SweepRequest.model_validate_json(status.sweep.request)
    base = Scenario.model_validate(request.base)
    rows = [("design", f"{request.design.type}, seed {request.design.seed}, {status.sweep.members} members "
                       f"({request.repetitions} repetition{'s' if request.repetitions > 1 else ''} each)")]
    for p in request.parameters:
        if p.values is not None:
            rows.append((p.path, ", ".join(str(v) for v in p.values)))
        else:
            r = p.axis()
            rows.append((p.path, f"{r.start:g} to {r.stop:g}" + (f", {r.num} points" if r.num else "")
                                 + (" (log)" if r.scale == "log" else "")))
    sim = base.simulation
    rows.append(("base", f"{base.operation.mode} mode, bearing {base.bearing.designation or 'paper'}, "
                         f"{sim.duration:g} s at {sim.sample_rate:g} Hz"))
    rows.append(("members", ", ".join(f"{n} {s}" for s, n in sorted(status.counts.items()))))
    if not request.analysis:
        rows.append(("analysis", "none (a dataset: the members' signals only)"))
    log_paths = {p.path for p in request.parameters if p.range is not None and p.range.scale == "log"}
    return rows, log_paths


def stored_rows(factory, entries: list[tuple], channels: list[str] | None):
    """(channels, attrs, generator of rows) for stored jobs: ``entries`` are (job, member, repetition,
    values); each member's signals are read from the database only when its row is written."""
    def signals_of(job_id: str) -> dict[str, np.ndarray]:
        with factory() as session:
            blob = blobs.signals_of(session, job_id)
        if blob is None:
            raise DatasetError(f"the signals of job {job_id} were pruned by the retention policy")
        return signals.read(blob).channels

    outputs = [json.loads(job.args)["outputs"] for job, *_ in entries]
    if channels is None:  # the channels every member has, in the first member's order
        channels = [c for c in outputs[0] if all(c in o for o in outputs)]
    with factory() as session:
        first = session.get(Result, entries[0][0].id)
    attrs = {"sample_rate": first.sample_rate, "engine_version": first.engine_version, "channels": channels,
             "members": len(entries)}

    def rows():
        for job, member, repetition, values in entries:
            yield labels(json.loads(job.args), job.id, member, repetition, values), signals_of(job.id)

    return channels, attrs, rows()
