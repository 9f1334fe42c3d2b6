"""One module per job kind, behind one protocol: ``run(job, context) -> JobOutput``.

``job`` is the claimed row (:class:`app.store.models.Job`, its arguments in ``job.args``);
``context`` (:class:`JobContext`) records progress and raises :class:`app.jobs.output.JobStopped`
at a checkpoint once the job must stop (cancelled, over its time limit, worker shutting down), so
every kind is cancellable and time-limited the same way.  Which module runs which kind, and how
it is retried, is the kind's entry in :mod:`app.jobs.kinds`; the worker
(:func:`app.jobs.worker.run_one`) only records outcomes.
"""

from __future__ import annotations

from app.jobs.handlers.context import JobContext

__all__ = ["JobContext"]
