"""The one guarded change of state, for every table with a status column and a declared machine
(:mod:`app.store.status`): jobs and webhook deliveries."""

from __future__ import annotations

from enum import StrEnum

from sqlalchemy import update
from sqlalchemy.orm import Session

from app.store.status import StateMachine


def transition(session: Session, model, machine: StateMachine, source: StrEnum, target: StrEnum, *where,
               **values) -> list[str]:
    """Rows of ``model`` in ``source`` that match ``where`` move to ``target`` with ``values``, in
    one conditional UPDATE; returns the ids that moved.

    Raises :class:`~app.store.status.IllegalTransition` for a change ``machine`` does not allow.
    A row that left ``source`` meanwhile (claimed, finished, rescued) is never overwritten: the
    condition on the status is part of the UPDATE (River's ``JobSetStateIfRunning``).
    """
    machine.check(source, target)
    return list(session.scalars(update(model).where(model.status == source, *where)
                                .values(status=target, **values).returning(model.id)))
