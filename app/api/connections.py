"""How ``bench serve`` holds its connections: uvicorn's h11 protocol with the deadlines and caps it lacks.

uvicorn closes an idle keep-alive connection and nothing else: a client that opens connections and
sends nothing, or sends its headers or its body a byte at a time, holds a descriptor (and, for a
body, a spool) as long as it likes (a hundred such connections were held for 70 s, the API's
descriptors went from 60 to 153).  :func:`protocol_class` makes the protocol ``uvicorn.Config(http=...)``
takes, which adds (docs/security.md, "Connections"):

- a header deadline: a connection that has not sent a request's complete headers within
  ``BENCH_HEADER_TIMEOUT`` of its opening (or of the previous response) is closed;
- a body deadline: a body must arrive within ``BENCH_BODY_TIMEOUT`` plus a second per
  ``BENCH_BODY_MIN_RATE`` bytes it brings (:func:`body_deadline`).  The route reading it answers
  408 at that moment (``api/deps.py::read_body``); the protocol closes the connection if the body
  is still arriving ``BODY_GRACE`` later (nobody reads it: the route answered without it);
- caps: a connection opened while ``BENCH_MAX_CONNECTIONS`` are open, or while its address holds
  ``BENCH_MAX_CONNECTIONS_PER_CLIENT``, is answered 503 (a problem document, ``Connection: close``)
  at its first request.

The protocol is h11's (uvicorn would pick httptools where it is installed): one parser, whose
states say where a request is (``their_state``: IDLE before the headers, SEND_BODY while the body
arrives, DONE after).
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from dataclasses import dataclass
from typing import Any, ClassVar

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from app.api.problems import problem_response
from app.core.config import Settings

log = logging.getLogger("bench.http")
# The route reading a body answers 408 at its deadline; the connection is cut this much later if
# the body is still arriving, so that the answer is not cut off by a close at the same instant.
BODY_GRACE = 5.0


def body_deadline(started: float, received: int, timeout: float, min_rate: float) -> float:
    """When a body that began at ``started`` (event-loop time) and has brought ``received`` bytes
    must be complete: ``timeout`` after it began plus a second per ``min_rate`` bytes (Apache
    mod_reqtimeout's MinRate).  A body arriving at ``min_rate`` or faster is never cut, however
    large; one arriving at half of it is cut after twice ``timeout``; one that stops, at once."""
    return started + timeout + received / min_rate


@dataclass(frozen=True)
class ConnectionLimits:
    header_timeout: float
    body_timeout: float
    body_min_rate: float
    max_connections: int
    max_per_client: int  # 0: no cap per address

    @classmethod
    def of(cls, settings: Settings) -> ConnectionLimits:
        return cls(settings.header_timeout, settings.body_timeout, settings.body_min_rate, settings.max_connections,
                   settings.max_connections_per_client)


def protocol_class(limits: ConnectionLimits) -> type[asyncio.Protocol]:
    """The protocol of one server (``uvicorn.Config(http=...)``): its connections share the
    limits and the count of open connections per client address."""
    return type("BenchH11Protocol", (LimitedH11Protocol,), {"limits": limits, "open_per_client": Counter()})


def _refusal(detail: str):
    """An ASGI app answering every request 503 with ``detail``, closing the connection after it."""
    async def refuse(scope, receive, send) -> None:
        response = problem_response(503, detail, scope.get("path", ""), headers={"Connection": "close",
                                                                                   "Retry-After": "5"})
        await response(scope, receive, send)
    return refuse


class LimitedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a header deadline, a body deadline and connection caps; made
    for a server by :func:`protocol_class`."""

    limits: ClassVar[ConnectionLimits]
    open_per_client: ClassVar[Counter[str]]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.header_timer: asyncio.TimerHandle | None = None
        self.body_timer: asyncio.TimerHandle | None = None
        self.body_started = 0.0
        self.body_received = 0
        self.body_graced = False
        self.responses = 0
        self.address: str | None = None  # the client address counted in open_per_client

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        limits = self.limits
        if self.client is not None:
            self.address = self.client[0]
            self.open_per_client[self.address] += 1
        refusal = None
        if len(self.connections) > limits.max_connections:
            refusal = (f"the server holds {limits.max_connections} connections, its limit "
                       f"(BENCH_MAX_CONNECTIONS); retry shortly")
        elif limits.max_per_client and self.address and self.open_per_client[self.address] > limits.max_per_client:
            refusal = (f"{self.address} holds {limits.max_per_client} connections to this server, the limit per "
                       f"client (BENCH_MAX_CONNECTIONS_PER_CLIENT); close some or retry shortly")
        if refusal:
            # Refused at its first request rather than at once: closing a connection the client is
            # writing to resets it, and the client would never read why.
            log.warning("connection refused: %s", refusal, extra={"client": self.address})
            self.app = _refusal(refusal)  # type: ignore[assignment]
        self._follow()

    def connection_lost(self, exc: Exception | None) -> None:
        self._release()
        super().connection_lost(exc)

    def handle_websocket_upgrade(self, event: h11.Request) -> None:
        self._release()  # the websocket protocol holds the connection from here, and loses it
        super().handle_websocket_upgrade(event)

    def _release(self) -> None:
        self._cancel(header=True, body=True)
        if self.address is not None:
            self.open_per_client[self.address] -= 1
            if self.open_per_client[self.address] <= 0:
                del self.open_per_client[self.address]
            self.address = None

    def data_received(self, data: bytes) -> None:
        if self.body_timer is not None:
            self.body_received += len(data)
        super().data_received(data)
        self._follow()

    def on_response_complete(self) -> None:
        self.responses += 1
        super().on_response_complete()
        if not self.transport.is_closing():
            self._follow()  # the next request's headers are due from now

    def _follow(self) -> None:
        """Arm or cancel the deadlines for where the client's request is now."""
        state = self.conn.their_state
        if state is h11.IDLE:
            if self.header_timer is None:
                self.header_timer = self.loop.call_later(self.limits.header_timeout, self._headers_overdue)
        elif state is h11.SEND_BODY:
            self._cancel(header=True)
            if self.body_timer is None:
                self.body_started, self.body_received, self.body_graced = self.loop.time(), 0, False
                self.body_timer = self.loop.call_at(self._body_due(), self._body_overdue)
        else:
            self._cancel(header=True, body=True)

    def _cancel(self, header: bool = False, body: bool = False) -> None:
        if header and self.header_timer is not None:
            self.header_timer.cancel()
            self.header_timer = None
        if body and self.body_timer is not None:
            self.body_timer.cancel()
            self.body_timer = None

    def _body_due(self) -> float:
        return body_deadline(self.body_started, self.body_received, self.limits.body_timeout, self.limits.body_min_rate)

    def _headers_overdue(self) -> None:
        self.header_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return
        received = len(self.conn.trailing_data[0])
        # A kept-alive connection that asked nothing more is uvicorn's to close quietly; one that began a
        # request, or never sent one, is a client too slow (or a slowloris).
        if received or not self.responses:
            log.info("closed a connection from %s: no complete request headers within %g s (%d bytes)",
                     self.address, self.limits.header_timeout, received,
                     extra={"client": self.address, "received": received})
        self.transport.close()

    def _body_overdue(self) -> None:
        self.body_timer = None
        if self.transport.is_closing() or self.conn.their_state is not h11.SEND_BODY:
            return
        due = self._body_due()
        if self.loop.time() < due:  # more of it came meanwhile: a later deadline
            self.body_timer = self.loop.call_at(due, self._body_overdue)
            return
        if self.cycle is not None and not self.cycle.response_started and not self.body_graced:
            # The route reading the body answers 408 at this deadline: give its answer time to go out.
            # Counted from now, not from the deadline, so that a stalled event loop that runs both
            # timers at once still lets the answer through.
            self.body_graced = True
            self.body_timer = self.loop.call_later(BODY_GRACE, self._body_overdue)
            return
        seconds = self.loop.time() - self.body_started
        log.info("closed a connection from %s: its request body stopped arriving (%d bytes in %.0f s)",
                 self.address, self.body_received, seconds, extra={"client": self.address, "received": self.body_received})
        self.transport.close()
