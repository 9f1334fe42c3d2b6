"""The states of a job, the transitions between them, and how often one is tried (no database
import: the reports, the CLI and the settings use them too).

    queued --claim--> running --complete--> succeeded
      |                  |------fail------> failed
      |                  |----cancel------> cancelled
      |                  '--release, retry, rescue--> queued
      '------cancel---------------------------------> cancelled

A job is born ``queued``, or ``succeeded`` when an identical earlier result is reused at
submission.  Every change of state goes through ``app.jobs.queue``'s one guarded primitive,
which refuses any change this table does not list; the database refuses any status outside
:class:`JobStatus` (a CHECK constraint, migration 0009).
"""

from enum import StrEnum

DEFAULT_MAX_ATTEMPTS = 3  # runs of a job before it fails for good (BENCH_MAX_ATTEMPTS)


class JobStatus(StrEnum):
    """A StrEnum: it is stored, compared and serialised as its value."""

    QUEUED = "queued"
    RUNNING = "running"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    CANCELLED = "cancelled"


UNFINISHED = (JobStatus.QUEUED, JobStatus.RUNNING)
FINISHED = (JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED)
INITIAL = (JobStatus.QUEUED, JobStatus.SUCCEEDED)

# Which state may follow which.  A running job goes back to queued when its worker hands it back
# (shutting down), when a transient error schedules a retry, and when the rescuer finds its lease
# expired; finished states are final.
TRANSITIONS: dict[JobStatus, frozenset[JobStatus]] = {
    JobStatus.QUEUED: frozenset({JobStatus.RUNNING, JobStatus.CANCELLED}),
    JobStatus.RUNNING: frozenset({JobStatus.SUCCEEDED, JobStatus.FAILED, JobStatus.CANCELLED, JobStatus.QUEUED}),
    JobStatus.SUCCEEDED: frozenset(),
    JobStatus.FAILED: frozenset(),
    JobStatus.CANCELLED: frozenset(),
}


class IllegalTransition(ValueError):
    """A change of state that :data:`TRANSITIONS` does not allow."""


def check_transition(current: JobStatus | str, target: JobStatus | str) -> None:
    """Raise :class:`IllegalTransition` unless a job may go from ``current`` to ``target``."""
    current, target = JobStatus(current), JobStatus(target)
    if target not in TRANSITIONS[current]:
        raise IllegalTransition(f"a job cannot go from {current} to {target}")
