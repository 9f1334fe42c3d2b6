"""The job kinds: one registry entry per kind says everything the queue and the worker need.

An entry names the kind's arguments model (validated on the way in, stored as canonical JSON in
``jobs.args``), how its input hash is formed (the result cache's key), whether an identical
earlier result may answer it (cache policy), its handler (``run(job, context) -> JobOutput``,
imported only by a worker: the API never loads the engine) and its retry policy.  The queue has
no per-kind code: ``queue.insert(kind, args, ...)`` and ``worker.run_one`` look the kind up here.

A new kind is a handler module in ``app/jobs/handlers/`` and one :func:`register` call below
(tests register kinds of their own the same way).
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel

from app.scenario.catalog import BEARING_CATALOG
from app.store.db import DATABASE_UNAVAILABLE


@dataclass(frozen=True)
class RetryPolicy:
    """How a kind's failures are retried.

    An exception of a ``transient`` class (the database went away, memory ran out) schedules the
    job again after ``delay(attempt)`` seconds, doubling from ``backoff_seconds`` up to
    ``max_backoff_seconds``, while attempts remain; any other exception is deterministic (a
    diverged simulation, an unreadable upload: the same input fails the same way) and fails the
    job at once.  A worker that dies mid-job (killed, out of memory) is found by the rescuer when
    its lease expires, and the job is scheduled the same way.
    """

    transient: tuple[type[BaseException], ...] = (*DATABASE_UNAVAILABLE, MemoryError)
    backoff_seconds: float = 2.0
    max_backoff_seconds: float = 300.0

    def is_transient(self, error: BaseException) -> bool:
        return isinstance(error, self.transient)

    def delay(self, attempt: int) -> float:
        """Seconds before attempt ``attempt + 1``, after ``attempt`` (1-based) has failed."""
        return min(self.max_backoff_seconds, self.backoff_seconds * 2 ** max(0, attempt - 1))


@dataclass(frozen=True)
class JobKind:
    """One kind of job.

    Attributes
    ----------
    name : stored in ``jobs.kind`` (at most 16 characters)
    args : the pydantic model of its arguments
    handler : ``"module:function"`` of ``run(job, context) -> JobOutput``, imported when first run
    serialize : the arguments as the canonical JSON stored in ``jobs.args``
    cacheable : an identical earlier result (same input hash, team and engine version) answers a
        new job at once
    retry : its :class:`RetryPolicy`
    labels : the values of the indexed columns listings and datasets filter on (``bearing``,
        ``defect``), from the arguments; None: the kind has none
    """

    name: str
    args: type[BaseModel]
    handler: str
    serialize: Callable[[Any], str]
    cacheable: bool = False
    retry: RetryPolicy = field(default_factory=RetryPolicy)
    labels: Callable[[Any], dict[str, str | None]] | None = None  # the jobs columns filters use

    def input_hash(self, document: str, content: bytes | None = None) -> str:
        """SHA-256 of the stored arguments and the uploaded content, if any."""
        digest = hashlib.sha256(document.encode())
        if content is not None:
            digest.update(content)
        return digest.hexdigest()

    def run(self, job, context):
        module, function = self.handler.split(":")
        return getattr(importlib.import_module(module), function)(job, context)


KINDS: dict[str, JobKind] = {}


def register(kind: JobKind) -> JobKind:
    if len(kind.name) > 16:
        raise ValueError(f"a job kind's name has at most 16 characters: {kind.name!r}")
    KINDS[kind.name] = kind
    return kind


def kind_of(name: str) -> JobKind:
    try:
        return KINDS[name]
    except KeyError:
        raise KeyError(f"no job kind {name!r} (known: {', '.join(sorted(KINDS))})") from None


def bearing_label(bearing) -> str | None:
    """The catalog designation a scenario's bearing is filtered by: its ``designation`` if it
    gives one (explicit fields beside it override the catalog's, as in the scenario); without
    one, ``paper`` where its geometry is the default, which is the paper's bearing (a scenario
    ``{}`` simulates it); None for a geometry of its own.  Migration 0013 labels stored jobs
    alike."""
    if bearing.designation is not None:
        return bearing.designation
    paper = BEARING_CATALOG["paper"]
    geometry = (bearing.n_balls, bearing.ball_diameter, bearing.pitch_diameter, bearing.contact_angle_deg)
    return paper.designation if geometry == (paper.n_balls, paper.ball_diameter, paper.pitch_diameter,
                                             paper.contact_angle_deg) else None


def simulation_labels(scenario) -> dict[str, str | None]:
    """A scenario's catalog bearing (:func:`bearing_label`) and the location of its defects:
    outer, inner or ball where every defect is there, none without defects, mixed otherwise."""
    locations = {d.location for d in scenario.defects}
    defect = "none" if not locations else (locations.pop() if len(locations) == 1 else "mixed")
    return {"bearing": bearing_label(scenario.bearing), "defect": defect}


def _register_builtin() -> None:
    from app.jobs.calibration import CalibrationRequest
    from app.jobs.calibration import request_json as calibration_json
    from app.jobs.measured import AnalysisRequest, request_json
    from app.jobs.sweeps import SweepJob
    from app.jobs.sweeps import request_json as sweep_json
    from app.scenario.models import Scenario

    register(JobKind("simulation", Scenario, "app.jobs.handlers.simulation:run",
                     serialize=lambda scenario: scenario.canonical_json(), cacheable=True,
                     labels=simulation_labels))
    register(JobKind("analysis", AnalysisRequest, "app.jobs.handlers.analysis:run", serialize=request_json))
    register(JobKind("calibration", CalibrationRequest, "app.jobs.handlers.calibration:run",
                     serialize=calibration_json))
    register(JobKind("sweep_fill", SweepJob, "app.jobs.handlers.sweeps:fill", serialize=sweep_json))
    register(JobKind("sweep_report", SweepJob, "app.jobs.handlers.sweeps:report", serialize=sweep_json))


_register_builtin()
