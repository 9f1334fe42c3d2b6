"""The states of a job, and how often one is tried (no database import: the reports, the CLI and the
settings use them too)."""

from enum import StrEnum

DEFAULT_MAX_ATTEMPTS = 3  # runs of a job before it fails for good (BENCH_MAX_ATTEMPTS)


class JobStatus(StrEnum):
    """A job moves QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED (a queued job may be
    cancelled at once; a running one may be handed back to QUEUED).  Every transition is a
    function of :mod:`app.jobs.queue`.  A StrEnum: it is stored, compared and serialised as its
    value."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


UNFINISHED = (JobStatus.QUEUED, JobStatus.RUNNING)
FINISHED = (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED)
