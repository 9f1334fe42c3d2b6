"""Completion webhooks: Standard Webhooks signatures, one delivery per completion, retries while
the receiver is down, and a job that never waits for any of it."""

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import httpx
import pytest
from sqlalchemy import select

from app.store.db import make_engine, session_factory
from app.store.models import Callback
from app.webhooks.signing import new_secret, sign, verify
from tests.service import free_port, start_server, stop_server, wait_for

SECRET = new_secret()
SHORT = {"defects": [{"location": "outer"}], "operation": {"mode": "prescribed"},
         "simulation": {"duration": 0.2, "sample_rate": 20000}, "outputs": ["acc_x"]}


def test_signatures_follow_the_standard_webhooks_test_vector():
    # The published example of the Standard Webhooks specification.
    secret, msg_id, timestamp, body = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw", "msg_p5jXN8AQM9LWM0D4loKWxJek", \
        1614265330, b'{"test": 2432232314}'
    assert sign(secret, msg_id, timestamp, body) == "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE="
    assert verify(secret, msg_id, timestamp, body, "v1,bm9wZQ== " + sign(secret, msg_id, timestamp, body))
    assert not verify(secret, msg_id, timestamp, body + b" ", sign(secret, msg_id, timestamp, body))


class Receiver:
    """An HTTP receiver on 127.0.0.1 that records every POST and answers 204."""

    def __init__(self, port: int):
        received = self.received = []

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = self.rfile.read(int(self.headers["content-length"]))
                received.append((dict(self.headers), body))
                self.send_response(204)
                self.end_headers()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", port), Handler)
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()

    def wait(self, count: int, timeout: float = 90) -> list[dict]:
        deadline = time.monotonic() + timeout
        while len(self.received) < count and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(1.5)  # a duplicate would arrive meanwhile
        messages = []
        for headers, body in self.received:
            headers = {k.lower(): v for k, v in headers.items()}
            assert verify(SECRET, headers["webhook-id"], int(headers["webhook-timestamp"]), body,
                          headers["webhook-signature"])
            messages.append({"id": headers["webhook-id"], **json.loads(body)})
        return messages


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('webhooks') / 'bench.db'}"
    proc, base = start_server(url, "--workers", "1", "--no-auth", webhook_secret=SECRET, webhook_retry_seconds="0.5")
    yield base, url
    stop_server(proc)


def test_a_finished_job_and_a_finished_sweep_are_each_announced_once_and_signed(service):
    base, _ = service
    receiver = Receiver(free_port())
    hook = f"http://127.0.0.1:{receiver.server.server_port}/bench"
    try:
        with httpx.Client(base_url=base, timeout=60) as c:
            job = c.post("/v1/jobs", json={"scenario": SHORT, "callback_url": hook}).json()
            sweep = c.post("/v1/sweeps", json={"base": SHORT, "callback_url": hook, "parameters": [
                {"path": "operation.speed_hz", "values": [10, 20]}]}).json()
            assert wait_for(c, job["id"])["status"] == "succeeded"
            messages = receiver.wait(2)
    finally:
        receiver.close()
    assert len(messages) == 2 and len({m["id"] for m in messages}) == 2
    by_type = {m["type"]: m for m in messages}
    assert by_type["job.finished"]["data"]["id"] == job["id"]
    assert by_type["job.finished"]["data"]["status"] == "succeeded"
    assert by_type["sweep.finished"]["data"]["id"] == sweep["id"]
    assert by_type["sweep.finished"]["data"]["counts"]["succeeded"] == 2


def test_a_receiver_that_is_down_is_retried_and_the_job_does_not_wait_for_it(service):
    base, url = service
    port = free_port()  # nothing listens here yet
    with httpx.Client(base_url=base, timeout=60) as c:
        job = c.post("/v1/jobs", json={"scenario": {**SHORT, "simulation": {**SHORT["simulation"], "seed": 5}},
                                       "callback_url": f"http://127.0.0.1:{port}/down"}).json()
        assert wait_for(c, job["id"])["status"] == "succeeded"
    engine = make_engine(url)
    factory = session_factory(engine)

    def callback() -> Callback:
        with factory() as session:
            return session.scalar(select(Callback).where(Callback.subject_id == job["id"]))

    deadline = time.monotonic() + 60
    while callback().attempts < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    failed = callback()
    assert failed.attempts >= 2 and failed.delivered_at is None and "ConnectError" in failed.last_error
    receiver = Receiver(port)
    try:
        messages = receiver.wait(1)
    finally:
        receiver.close()
        engine.dispose()
    assert [m["data"]["id"] for m in messages] == [job["id"]]
    assert callback().delivered_at is not None and callback().last_error is None
