"""Slow and greedy clients against a real `bench serve` on loopback, over raw sockets: connections
that send their headers or their body too slowly are cut at their deadlines, a client's or the
server's connections are capped, and a client that hangs up is one log line, not a 500.

The slow clients send a byte every half second: that pace is the behaviour under test, not a wait.
Everything else waits for a condition within a generous bound."""

import json
import os
import selectors
import socket
import time

import httpx
import pytest

from tests.service import log_tail, start_server, stop_server

pytestmark = pytest.mark.service

HEADER_TIMEOUT, BODY_TIMEOUT, BODY_MIN_RATE = 4, 3, 1000  # the header deadline apart from uvicorn's 5 s keep-alive
BOUND = 90  # s: far above every deadline; a connection still open then was never going to be closed


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    url = f"sqlite:///{tmp_path_factory.mktemp('connections') / 'bench.db'}"
    proc, base = start_server(url, "--no-workers", "--no-auth", header_timeout=str(HEADER_TIMEOUT),
                              body_timeout=str(BODY_TIMEOUT), body_min_rate=str(BODY_MIN_RATE),
                              max_connections_per_client="0")  # a hundred slow sockets come from one address
    yield {"base": base, "proc": proc, "port": int(base.rsplit(":", 1)[1])}
    stop_server(proc)


def descriptors(proc) -> int:
    return len(os.listdir(f"/proc/{proc.pid}/fd"))


def wait_until(condition, what: str, bound: float = BOUND):
    deadline = time.monotonic() + bound
    while time.monotonic() < deadline:
        if value := condition():
            return value
        time.sleep(0.1)
    pytest.fail(f"not within {bound} s: {what}")


def from_address(address: str, base: str) -> httpx.Client:
    """A client whose connections come from another loopback address: another client, to the server."""
    return httpx.Client(base_url=base, transport=httpx.HTTPTransport(local_address=address), timeout=30)


def open_slow(port: int, n: int, start: bytes) -> list[socket.socket]:
    sockets = []
    for _ in range(n):
        s = socket.create_connection(("127.0.0.1", port))
        s.sendall(start)
        sockets.append(s)
    return sockets


def dribble(sockets: list[socket.socket], more: bytes, bound: float = BOUND) -> list[tuple[float | None, bytes]]:
    """Send ``more`` a byte every half second on each socket until the server closes it (end of
    file or a reset); returns, per socket, when it was closed (``time.monotonic()``; None: still
    open after ``bound``) and what the server answered meanwhile."""
    started = time.monotonic()
    closed: dict[socket.socket, float] = {}
    answers = {s: b"" for s in sockets}
    selector = selectors.DefaultSelector()
    for s in sockets:
        selector.register(s, selectors.EVENT_READ)
    sent, next_byte = 0, started
    while len(closed) < len(sockets) and time.monotonic() - started < bound:
        for key, _ in selector.select(timeout=max(0.0, next_byte - time.monotonic())):
            s = key.fileobj
            try:
                data = s.recv(65536)
            except ConnectionError:
                data = b""
            answers[s] += data
            if not data:
                closed[s] = time.monotonic()
                selector.unregister(s)
        if time.monotonic() >= next_byte and sent < len(more):
            for s in sockets:
                if s not in closed:
                    try:
                        s.send(more[sent:sent + 1])
                    except OSError:  # reset: the read says so next
                        pass
            sent, next_byte = sent + 1, next_byte + 0.5
        elif sent >= len(more):
            next_byte = time.monotonic() + 0.5
    for s in sockets:
        s.close()
    return [(closed.get(s), answers[s]) for s in sockets]


def test_connections_that_send_their_headers_too_slowly_are_closed_and_others_are_served(server):
    proc = server["proc"]
    before, opened = descriptors(proc), time.monotonic()
    slow = open_slow(server["port"], 100, b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n")
    # Another client is served while the hundred are held (the server has their descriptors).
    # (``before`` may count a connection of start_server's that was closing.)
    wait_until(lambda: descriptors(proc) >= before + 90, "the server to accept the hundred connections")
    with from_address("127.0.0.2", server["base"]) as other:
        assert other.get("/healthz").status_code == 200
    outcomes = dribble(slow, b"X-Slow: " + b"a" * 400)  # the headers never end
    still_open = [o for o in outcomes if o[0] is None]
    assert not still_open, f"{len(still_open)} of 100 connections still open after {BOUND} s"
    assert min(closed for closed, _ in outcomes) - opened >= HEADER_TIMEOUT - 0.1  # at the deadline, by nothing sooner
    assert all(answer == b"" for _, answer in outcomes)  # closed, not answered: there is no request to answer
    wait_until(lambda: descriptors(proc) <= before + 5, "the server to release the hundred descriptors")
    assert f"no complete request headers within {HEADER_TIMEOUT} s" in log_tail(proc, 200_000)


def test_bodies_that_arrive_too_slowly_are_answered_408_and_a_body_at_the_floor_rate_is_not(server):
    proc, base = server["proc"], server["base"]
    before = descriptors(proc)
    head = (b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: 100000\r\n\r\n{")
    slow = open_slow(server["port"], 100, head)
    wait_until(lambda: descriptors(proc) >= before + 90, "the server to accept the hundred connections")
    with from_address("127.0.0.2", base) as other:
        assert other.post("/v1/jobs", json={"scenario": {}}).status_code == 202
    outcomes = dribble(slow, b" " * 400)  # 2 bytes a second, far below the floor of 1000
    still_open = [o for o in outcomes if o[0] is None]
    assert not still_open, f"{len(still_open)} of 100 connections still open after {BOUND} s"
    # Answered 408 where the client read the answer before the close (a client still writing may
    # see the close as a reset and lose it), and never anything else.
    assert all(answer == b"" or answer.startswith(b"HTTP/1.1 408 ") for _, answer in outcomes)
    wait_until(lambda: descriptors(proc) <= before + 5, "the server to release the hundred descriptors")

    # A body that stops: the 408 says why, and the connection is closed after it.
    sent = b' "scenario": '
    quiet = open_slow(server["port"], 1, head + sent)
    (closed, answer), = dribble(quiet, b"")
    assert closed is not None and answer.startswith(b"HTTP/1.1 408 "), answer
    assert b"connection: close" in answer.lower()
    problem = json.loads(answer.split(b"\r\n\r\n", 1)[1])
    assert problem["status"] == 408 and f"{len(b'{' + sent)} bytes in" in problem["detail"]
    assert "plus 1 s per 1000 bytes" in problem["detail"]

    # A body slower than the timeout but well above the floor rate arrives whole: each chunk buys time.
    body = json.dumps({"scenario": {}, "tags": ["slow-upload"]}).encode()
    body = body[:-1] + b" " * (40_000 - len(body)) + b"}"
    steady = open_slow(server["port"], 1, b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: "
                                          b"application/json\r\nContent-Length: 40000\r\n\r\n")[0]
    started = time.monotonic()
    for i in range(0, len(body), 5000):  # 10 kB/s: ten times the floor, for longer than BODY_TIMEOUT
        steady.sendall(body[i:i + 5000])
        time.sleep(0.5)
    assert time.monotonic() - started > BODY_TIMEOUT
    steady.settimeout(60)
    assert steady.recv(65536).startswith(b"HTTP/1.1 202 ")
    steady.close()


def test_a_client_that_hangs_up_mid_request_is_one_log_line_not_a_500(server):
    proc = server["proc"]
    for path, kind in (("/v1/jobs", b"application/json"), ("/v1/analyses?format=csv&bearing=6205&speed_hz=30",
                                                           b"text/csv")):
        s = socket.create_connection(("127.0.0.1", server["port"]))
        s.sendall(f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: ".encode() + kind
                  + b"\r\nContent-Length: 5000\r\n\r\n" + b" " * 100)
        s.close()
    line = "client disconnected before its request was read: POST /v1/analyses"
    wait_until(lambda: line in log_tail(proc, 200_000), "the disconnect to be logged")
    log = log_tail(proc, 200_000)
    assert "client disconnected before its request was read: POST /v1/jobs" in log
    assert "Traceback" not in log and "Exception in ASGI application" not in log, log[-3000:]
    assert "status=500" not in log and "status=499" in log


def test_connections_over_the_per_client_and_the_server_caps_are_answered_503(tmp_path):
    proc, base = start_server(f"sqlite:///{tmp_path / 'caps.db'}", "--no-workers", "--no-auth",
                              max_connections_per_client="10", max_connections="30", header_timeout="600")
    port = int(base.rsplit(":", 1)[1])
    held = []
    try:
        def idle(address: str, n: int) -> None:
            for _ in range(n):
                held.append(socket.create_connection(("127.0.0.1", port), source_address=(address, 0)))

        def status(address: str) -> tuple[int, str]:
            with from_address(address, base) as c:
                r = c.get("/healthz")
            return r.status_code, r.text

        idle("127.0.0.1", 10)
        code, text = status("127.0.0.1")  # the eleventh of one address
        assert code == 503 and "BENCH_MAX_CONNECTIONS_PER_CLIENT" in text, text
        assert status("127.0.0.2")[0] == 200  # another client is served meanwhile
        idle("127.0.0.3", 10)
        idle("127.0.0.4", 10)
        code, text = wait_until(lambda: (r := status("127.0.0.5"))[0] == 503 and r, "the server's cap to be reached")
        assert "(BENCH_MAX_CONNECTIONS)" in text and json.loads(text)["status"] == 503
        for s in held[:5]:
            s.close()
        wait_until(lambda: status("127.0.0.5")[0] == 200, "a freed connection to be served again")
        assert status("127.0.0.1")[0] == 200  # the address has five connections now, under its cap
    finally:
        for s in held:
            s.close()
        stop_server(proc)
