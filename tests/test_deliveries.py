"""Webhook deliveries as a declared state machine, in process on real databases with a real
receiver on 127.0.0.1: the table, the claim in a sender's name, outcomes recorded only by the
holder of the lease, the rescue of a dead sender's delivery, and the migration of stored rows."""

import threading
from datetime import timedelta
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import pytest
from sqlalchemy import select, text, update
from sqlalchemy.exc import DBAPIError

from app.api.schemas import DeliveryView
from app.jobs import queue
from app.scenario import load_scenario
from app.store.db import make_engine, session_factory, transaction, utcnow
from app.store.migrate import upgrade
from app.store.models import Callback
from app.store.status import DELIVERIES, CallbackStatus, IllegalTransition
from app.store.transitions import transition
from app.webhooks import delivery
from app.webhooks.signing import new_secret

SECRET = new_secret()
SCENARIO = load_scenario({"simulation": {"duration": 0.01}})


class Receiver:
    """Answers every POST with ``status``; counts them."""

    def __init__(self, status: int = 204):
        self.posts = 0
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                self.rfile.read(int(self.headers["content-length"]))
                receiver.posts += 1
                self.send_response(status)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_port}/hook"
        self.ports = (self.server.server_port,)  # what BENCH_WEBHOOK_PORTS would list for it
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def receiver():
    made = []

    def make(status: int = 204) -> Receiver:
        made.append(Receiver(status))
        return made[-1]

    yield make
    for r in made:
        r.close()


def finished_job_with_callback(factory, url: str) -> Callback:
    """A job that has finished (cancelled while queued) with its webhook: the callback is due."""
    job, _ = queue.insert(factory, "simulation", SCENARIO, reuse=False, callback_url=url)
    queue.cancel(factory, job.id)
    return callback_of(factory, job.id)


def callback_of(factory, job_id: str) -> Callback:
    with factory() as session:
        return session.scalar(select(Callback).where(Callback.subject_id == job_id))


def test_the_delivery_table_allows_exactly_its_edges():
    P, S, D, G = CallbackStatus.PENDING, CallbackStatus.SENDING, CallbackStatus.DELIVERED, CallbackStatus.GAVE_UP
    allowed = {(P, S), (S, D), (S, G), (S, P)}
    for source in CallbackStatus:
        for target in CallbackStatus:
            if (source, target) in allowed:
                DELIVERIES.check(source, target)
            else:
                with pytest.raises(IllegalTransition, match=f"a webhook cannot go from {source} to {target}"):
                    DELIVERIES.check(source, target)


def test_a_callback_is_claimed_only_once_its_subject_has_finished(factory, receiver):
    hook = receiver()
    job, _ = queue.insert(factory, "simulation", SCENARIO, reuse=False, callback_url=hook.url)
    assert callback_of(factory, job.id).status == "pending"
    assert not delivery._claim(factory, callback_of(factory, job.id).id, "a", utcnow())  # still queued
    queue.cancel(factory, job.id)
    callback = callback_of(factory, job.id)
    assert delivery._claim(factory, callback.id, "a", utcnow())
    assert not delivery._claim(factory, callback.id, "b", utcnow())  # held by a
    held = callback_of(factory, job.id)
    assert (held.status, held.sender_id) == ("sending", "a") and held.lease_until > utcnow()

    assert delivery.deliver(factory, held, "a", SECRET, 1.0, allow_private=True, ports=hook.ports)
    done = callback_of(factory, job.id)
    assert (done.status, done.attempts, done.sender_id, done.lease_until) == ("delivered", 1, None, None)
    assert done.delivered_at is not None and hook.posts == 1
    view = DeliveryView.of(done)
    assert view.status == "delivered" and view.model_dump(mode="json")["status"] == "delivered"


def test_a_failed_attempt_is_pending_again_and_the_last_one_gives_up(factory, receiver):
    hook = receiver(503)
    callback = finished_job_with_callback(factory, hook.url)
    assert delivery._claim(factory, callback.id, "a", utcnow())
    assert not delivery.deliver(factory, callback_of(factory, callback.subject_id), "a", SECRET, 30.0,
                                allow_private=True, ports=hook.ports)
    retried = callback_of(factory, callback.subject_id)
    assert (retried.status, retried.attempts, retried.last_error) == ("pending", 1, "HTTP 503")
    assert retried.next_attempt_at - utcnow() > timedelta(seconds=20)  # 30 s back-off
    assert not delivery._claim(factory, callback.id, "a", utcnow())  # not before its time

    with transaction(factory) as session:  # the next attempt is the last
        session.execute(update(Callback).where(Callback.id == callback.id)
                        .values(attempts=delivery.MAX_ATTEMPTS - 1, next_attempt_at=None))
    assert delivery._claim(factory, callback.id, "a", utcnow())
    delivery.deliver(factory, callback_of(factory, callback.subject_id), "a", SECRET, 30.0, allow_private=True,
                     ports=hook.ports)
    last = callback_of(factory, callback.subject_id)
    assert (last.status, last.attempts) == ("gave_up", delivery.MAX_ATTEMPTS) and last.gave_up_at is not None
    assert not delivery._claim(factory, callback.id, "a", utcnow())  # final


def test_a_dead_senders_delivery_is_rescued_and_its_late_outcome_not_recorded(factory, receiver):
    hook = receiver()
    callback = finished_job_with_callback(factory, hook.url)
    assert delivery._claim(factory, callback.id, "dead", utcnow())
    assert delivery.rescue_expired(factory, utcnow()) == 0  # the lease holds
    later = utcnow() + delivery.LEASE + timedelta(seconds=1)
    assert delivery.rescue_expired(factory, later) == 1
    assert callback_of(factory, callback.subject_id).status == "pending"
    assert delivery._claim(factory, callback.id, "alive", later)

    # The first sender wakes up and finishes its POST: the receiver got it, the row is not its own.
    assert delivery.deliver(factory, callback, "dead", SECRET, 1.0, allow_private=True, ports=hook.ports)
    row = callback_of(factory, callback.subject_id)
    assert (row.status, row.sender_id, row.attempts) == ("sending", "alive", 0)
    assert delivery.deliver(factory, row, "alive", SECRET, 1.0, allow_private=True, ports=hook.ports)
    assert callback_of(factory, callback.subject_id).status == "delivered" and hook.posts == 2


def test_no_delivery_status_outside_the_table_reaches_the_database(factory):
    callback = finished_job_with_callback(factory, "https://example.org/hook")
    with factory() as session, session.begin():
        with pytest.raises(IllegalTransition):
            transition(session, Callback, DELIVERIES, CallbackStatus.DELIVERED, CallbackStatus.PENDING,
                                Callback.id == callback.id)
    for status in ("done", "PENDING", ""):
        with factory() as session, pytest.raises(DBAPIError, match="ck_callbacks_status"), session.begin():
            session.execute(update(Callback).where(Callback.id == callback.id).values(status=status))
    assert callback_of(factory, callback.subject_id).status == "pending"


def test_the_migration_gives_stored_callbacks_their_status(database_url):
    upgrade(database_url, "0010")
    engine = make_engine(database_url)
    now = utcnow()
    rows = {"msg_delivered": ("delivered_at", "delivered"), "msg_gave_up": ("gave_up_at", "gave_up"),
            "msg_leased": ("lease_until", "pending"), "msg_waiting": (None, "pending")}
    with engine.begin() as connection:
        for callback_id, (column, _) in rows.items():
            connection.execute(text("INSERT INTO callbacks (id, kind, subject_id, url, created_at, attempts) "
                                    "VALUES (:id, 'job', 'j', 'https://example.org', :now, 0)"),
                               {"id": callback_id, "now": now})
            if column:
                connection.execute(text(f"UPDATE callbacks SET {column} = :now WHERE id = :id"),
                                   {"id": callback_id, "now": now + timedelta(minutes=1)})
    engine.dispose()
    upgrade(database_url)
    engine = make_engine(database_url)
    with session_factory(engine)() as session:
        for callback_id, (_, status) in rows.items():
            row = session.get(Callback, callback_id)
            assert row.status == status, callback_id
            assert row.lease_until is None
    engine.dispose()
