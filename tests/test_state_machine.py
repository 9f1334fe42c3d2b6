"""The queue as a declared state machine: the transition table, the database's refusal of an
unknown status, and run_one with job kinds of the test's own (in process, on real databases)."""

import threading
from datetime import timedelta

import pytest
from pydantic import BaseModel
from sqlalchemy import text, update
from sqlalchemy.exc import DBAPIError

from app.core.config import Settings
from app.jobs import queue
from app.jobs.kinds import KINDS, JobKind, RetryPolicy, register
from app.jobs.output import JobOutput, JobStopped
from app.jobs.worker import Outcome, run_one
from app.store.db import WRITE, make_engine, utcnow
from app.store.models import Job
from app.store.status import TRANSITIONS, IllegalTransition, JobStatus, check_transition


def test_the_transition_table_allows_exactly_its_edges():
    allowed = {(JobStatus.QUEUED, JobStatus.RUNNING), (JobStatus.QUEUED, JobStatus.CANCELLED),
               (JobStatus.RUNNING, JobStatus.SUCCEEDED), (JobStatus.RUNNING, JobStatus.FAILED),
               (JobStatus.RUNNING, JobStatus.CANCELLED), (JobStatus.RUNNING, JobStatus.QUEUED)}
    assert set(TRANSITIONS) == set(JobStatus)
    for source in JobStatus:
        for target in JobStatus:
            if (source, target) in allowed:
                check_transition(source, target)
            else:
                with pytest.raises(IllegalTransition, match=f"from {source} to {target}"):
                    check_transition(source, target)


# --- a kind of this test's own: what it does is told by its arguments ----------------------------

class Behaviour(BaseModel):
    does: str  # succeed, transient, diverge, stop, lose


class Transient(Exception):
    pass


def behave(job, context):
    does = Behaviour.model_validate_json(job.args).does
    if does == "transient":
        raise Transient("the network went away")
    if does == "diverge":
        raise ValueError("the same input fails the same way")
    if does == "stop":
        raise JobStopped
    if does == "lose":  # another worker took the job meanwhile (its lease expired)
        with context.factory() as session, session.begin():
            session.execute(update(Job).where(Job.id == job.id).values(worker_id="someone else"))
    context.checkpoint(0.5)
    return JobOutput(summary={"did": does}, signals=b"signals", sample_rate=1.0, engine_version="test", artefacts=[])


@pytest.fixture(scope="module", autouse=True)
def test_kind():
    register(JobKind("test", Behaviour, f"{__name__}:behave", serialize=lambda args: args.model_dump_json(),
                     retry=RetryPolicy(transient=(Transient,), backoff_seconds=30.0)))
    yield
    KINDS.pop("test")


SETTINGS = Settings(job_time_limit=60, lease_seconds=30)


def run(factory, does: str, max_attempts: int = 3, stopping=lambda: False) -> tuple[Outcome, Job]:
    job, _ = queue.insert(factory, "test", Behaviour(does=does), max_attempts=max_attempts)
    claimed = queue.claim(factory, "w1", 30)
    assert claimed.id == job.id
    outcome = run_one(factory, claimed, "w1", SETTINGS, stopping)
    return outcome, queue.get(factory, job.id)


def test_a_kind_registered_in_one_line_runs_through_the_worker(factory):
    outcome, job = run(factory, "succeed")
    assert outcome is Outcome.SUCCEEDED and job.status == "succeeded" and job.progress == 1.0
    assert job.kind == "test" and job.args == '{"does":"succeed"}'


def test_a_transient_error_is_retried_after_the_back_off_and_counts_as_an_attempt(factory):
    outcome, job = run(factory, "transient")
    assert outcome is Outcome.RETRYING and job.status == "queued" and job.attempts == 1
    assert "Transient: the network went away" in job.error
    assert job.scheduled_at - utcnow() > timedelta(seconds=20)  # 30 s back-off
    assert queue.claim(factory, "w2", 30) is None  # not before its time
    from app.views import JobView

    view = JobView.of(job)
    assert view.status == "queued" and view.scheduled_at is not None and view.scheduled_at.tzinfo is not None


def test_a_transient_error_on_the_last_attempt_fails_the_job(factory):
    outcome, job = run(factory, "transient", max_attempts=1)
    assert outcome is Outcome.FAILED and job.status == "failed"


def test_a_deterministic_error_fails_at_once(factory):
    outcome, job = run(factory, "diverge")
    assert outcome is Outcome.FAILED and job.status == "failed" and job.attempts == 1
    assert job.error == "ValueError: the same input fails the same way"


def test_a_stopped_job_is_cancelled_or_handed_back(factory):
    outcome, job = run(factory, "stop")
    assert outcome is Outcome.CANCELLED and job.status == "cancelled"
    outcome, job = run(factory, "stop", stopping=lambda: True)
    assert outcome is Outcome.RELEASED and job.status == "queued" and job.attempts == 0


def test_a_job_lost_meanwhile_is_not_recorded(factory):
    outcome, job = run(factory, "lose")
    assert outcome is Outcome.LOST and job.status == "running" and job.worker_id == "someone else"
    with factory() as session:
        assert session.execute(text("SELECT count(*) FROM results")).scalar() == 0


def test_no_change_outside_the_table_reaches_the_database(factory):
    job, _ = queue.insert(factory, "test", Behaviour(does="succeed"))
    with factory() as session, session.begin():
        with pytest.raises(IllegalTransition):
            queue.transition(session, JobStatus.SUCCEEDED, JobStatus.RUNNING, Job.id == job.id)
    for status in ("finished", "QUEUED", ""):
        with factory() as session, pytest.raises(DBAPIError, match="ck_jobs_status"), session.begin():
            session.execute(update(Job).where(Job.id == job.id).values(status=status))
    assert queue.get(factory, job.id).status == "queued"


def test_an_idle_worker_only_reads(factory, database_url):
    """While another connection holds the write lock, the idle check answers (a write would wait
    for the lock); on PostgreSQL a row lock on the job does not hold it up either."""
    job, _ = queue.insert(factory, "test", Behaviour(does="succeed"))
    engine = make_engine(database_url)
    with engine.connect().execution_options(**WRITE) as holder:
        holder.begin()  # SQLite: BEGIN IMMEDIATE, the database's write lock
        holder.execute(text("UPDATE jobs SET progress = 0.5 WHERE id = :id"), {"id": job.id})
        assert queue.has_claimable(factory)
        holder.rollback()
    engine.dispose()


def test_an_insert_wakes_a_waiting_postgresql_worker(factory, database_url, monkeypatch):
    from app.jobs import wakeup

    if make_engine(database_url).dialect.name != "postgresql":
        pytest.skip("LISTEN/NOTIFY is PostgreSQL's; a SQLite worker reads every IDLE_SLEEP")
    monkeypatch.setattr(wakeup, "POLL_SECONDS", 600.0)  # only the notification can end the wait
    waiter = wakeup.Wakeup(database_url)
    waiter.listen()  # before the insert: a NOTIFY reaches the sessions listening when it commits
    done = threading.Event()
    thread = threading.Thread(target=lambda: (waiter.wait(), done.set()), daemon=True)
    thread.start()
    queue.insert(factory, "test", Behaviour(does="succeed"))
    assert done.wait(60), "the insert's NOTIFY did not wake the worker"
    waiter.close()


def test_a_kind_takes_only_its_own_arguments_model():
    with pytest.raises(TypeError, match="arguments are a Behaviour, not a dict"):
        queue.new("test", {"does": "succeed"})
