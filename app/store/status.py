"""The states of a job and of a webhook delivery, the transitions between them, and how often a
job is tried (no database import: the reports, the CLI and the settings use them too).

    queued --claim--> running --complete--> succeeded
      |                  |------fail------> failed
      |                  |----cancel------> cancelled
      |                  '--release, retry, rescue--> queued
      '------cancel---------------------------------> cancelled

A job is born ``queued``, or ``succeeded`` when an identical earlier result is reused at
submission.  Every change of state goes through ``app.jobs.queue``'s one guarded primitive,
which refuses any change this table does not list; the database refuses any status outside
:class:`JobStatus` (a CHECK constraint, migration 0009).

A completion webhook (``callbacks``) has a machine of its own, :data:`DELIVERIES`, driven by the
same primitive (:func:`app.store.transitions.transition`):

    pending --claim--> sending --2xx--> delivered
       ^                  |----last attempt fails--> gave_up
       '--retry, rescue---'
"""

from collections.abc import Mapping
from dataclasses import dataclass
from enum import StrEnum
from typing import Generic, TypeVar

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
    """A change of state that a :class:`StateMachine` does not allow."""


State = TypeVar("State", bound=StrEnum)


@dataclass(frozen=True)
class StateMachine(Generic[State]):
    """What a row of one table may become: ``edges[state]`` are the states that may follow it."""

    subject: str  # "a job", "a webhook": for the error message
    states: type[State]
    edges: Mapping[State, frozenset[State]]

    def check(self, current: State | str, target: State | str) -> None:
        """Raise :class:`IllegalTransition` unless ``current`` may become ``target``."""
        current, target = self.states(current), self.states(target)
        if target not in self.edges[current]:
            raise IllegalTransition(f"{self.subject} cannot go from {current} to {target}")


JOBS = StateMachine("a job", JobStatus, TRANSITIONS)


def check_transition(current: JobStatus | str, target: JobStatus | str) -> None:
    """Raise :class:`IllegalTransition` unless a job may go from ``current`` to ``target``."""
    JOBS.check(current, target)


class CallbackStatus(StrEnum):
    """Where a completion webhook's delivery stands."""

    PENDING = "pending"  # waiting for its subject to finish, or for its next attempt
    SENDING = "sending"  # a sender holds it (a lease) and is posting it
    DELIVERED = "delivered"  # a receiver answered 2xx
    GAVE_UP = "gave_up"  # every attempt failed


# A sender hands a failed attempt back to pending (with the time of the next one), and so does
# the rescue of a sender that died holding its lease.
DELIVERIES = StateMachine("a webhook", CallbackStatus, {
    CallbackStatus.PENDING: frozenset({CallbackStatus.SENDING}),
    CallbackStatus.SENDING: frozenset({CallbackStatus.DELIVERED, CallbackStatus.GAVE_UP, CallbackStatus.PENDING}),
    CallbackStatus.DELIVERED: frozenset(),
    CallbackStatus.GAVE_UP: frozenset(),
})
