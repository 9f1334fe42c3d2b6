"""Dependencies of the routes: the session factory, the caller's identity, the server's settings,
the JSON body, the job filters of listings and datasets, the channel selection of downloads.

A route takes them as ``FactoryDep``, ``CallerDep`` and ``SettingsDep`` (``Annotated``
dependencies, as in FastAPI's full-stack template), so that a test replaces any of them with
``app.dependency_overrides``; the settings are the app's (``create_app(..., settings=...)``),
read once, not from the environment at every request."""

from __future__ import annotations

import asyncio
import json
import logging
import re
import tempfile
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Header, Query, Request
from sqlalchemy import true
from sqlalchemy.orm import Session, sessionmaker

from app.api.connections import body_deadline
from app.api.problems import Problem
from app.auth.keys import find_key
from app.core.config import Settings
from app.jobs import queue
from app.jobs.service import JobFilters
from app.scenario.catalog import lookup_bearing
from app.webhooks.addresses import url_refusal

Factory = sessionmaker[Session]
log = logging.getLogger("bench.api")


@dataclass(frozen=True)
class Caller:
    """Who is asking: a key's id, name, team and role (or the single local user of a server
    without keys, who is an admin)."""

    id: str | None  # the API key's id (None: the local user)
    name: str
    admin: bool
    team: str | None = None

    def sees(self, row) -> bool:
        """Whether a job or sweep is visible to this caller: its team's, or any for an admin."""
        return self.admin or (row.team is not None and row.team == self.team)

    def visible(self, model):
        """The SQL condition of :meth:`sees` on ``model`` (Job or Sweep)."""
        return true() if self.admin else model.team == self.team


LOCAL_USER = Caller(id=None, name="local", admin=True)


def get_factory(request: Request) -> sessionmaker[Session]:
    return request.app.state.factory


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_caller(request: Request, authorization: str | None = Header(None)) -> Caller:
    if not request.app.state.auth:
        if authorization and not request.app.state.warned_ignored_key:
            # Answered as the local user all the same, but said once: a script that sends a key
            # (perhaps a bogus one) to a server without keys would otherwise never learn it is ignored.
            request.app.state.warned_ignored_key = True
            log.warning("a request carries an Authorization header, which this server ignores: it runs without API "
                        "keys (bench serve --no-auth) and answers every caller as the local admin")
        return LOCAL_USER
    if not authorization or not authorization.lower().startswith("bearer "):
        raise Problem(401, "an API key is required: Authorization: Bearer <key> (bench keys create NAME)",
                      headers={"WWW-Authenticate": "Bearer"})
    key = find_key(request.app.state.factory, authorization[7:].strip())
    if key is None:
        raise Problem(401, "unknown, revoked or expired API key", headers={"WWW-Authenticate": "Bearer"})
    return Caller(id=key.id, name=key.name, admin=key.admin, team=key.team)


FactoryDep = Annotated[sessionmaker[Session], Depends(get_factory)]
CallerDep = Annotated[Caller, Depends(get_caller)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


JSON_TYPES = ("application/json", "application/problem+json")
SPOOL_BYTES = 1 << 20  # of a request body held in memory while it arrives; the rest waits on disk


def content_type(request: Request) -> str:
    return request.headers.get("content-type", "").split(";")[0].strip().lower()


async def read_body(request: Request, limit: int) -> bytes:
    """The request body, refused with 413 as soon as it is known to exceed ``limit`` bytes: from
    its Content-Length before anything is read, else (chunked) while it arrives."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit:
        raise Problem(413, f"the request has {declared} bytes; the limit is {limit}")
    # Spooled, not a list of chunks: past SPOOL_BYTES the body waits on disk, so that a body refused
    # at its limit leaves nothing behind in the API's heap (thousands of small freed chunks are not
    # given back to the system; one buffer or file is).
    size = 0
    settings: Settings = request.app.state.settings
    loop = asyncio.get_running_loop()
    started = loop.time()
    with tempfile.SpooledTemporaryFile(max_size=SPOOL_BYTES) as spool:
        try:
            # A body that stops coming (or trickles below BENCH_BODY_MIN_RATE) is answered 408 at its
            # deadline, which each chunk moves on: a slow client would hold the connection and the spool.
            async with asyncio.timeout_at(body_deadline(started, 0, settings.body_timeout,
                                                        settings.body_min_rate)) as deadline:
                async for chunk in request.stream():
                    size += len(chunk)
                    if size > limit:
                        raise Problem(413, f"the request has more than {limit} bytes, the limit")
                    spool.write(chunk)
                    deadline.reschedule(body_deadline(started, size, settings.body_timeout, settings.body_min_rate))
        except TimeoutError:
            raise Problem(408, f"the request body stopped arriving: {size} bytes in {loop.time() - started:.0f} s; a "
                               f"body has {settings.body_timeout:g} s plus 1 s per {settings.body_min_rate:g} bytes",
                          headers={"Connection": "close"}) from None
        spool.seek(0)
        return spool.read()


async def read_json_body(request: Request, settings: Settings) -> dict:
    """The request body as a JSON object: 413 over the size limit, 415 for another content type,
    400 if not JSON or nested deeper than MAX_JSON_DEPTH, 422 if empty or not an object."""
    # No type is taken as JSON; a browser's cross-site form (text/plain, form types) is refused.
    if content_type(request) not in JSON_TYPES + ("",):
        raise Problem(415, f"the body must be application/json, not {content_type(request)}")
    body = await read_body(request, settings.max_request_bytes)
    if not body.strip():
        message = "a JSON object is required"
        raise Problem.field("body", message)
    if ESCAPED_NUL.search(body):  # PostgreSQL cannot store it in text; nobody means it
        message = "NUL characters (\\u0000) are not accepted"
        raise Problem.field("body", message)
    if json_depth(body) > MAX_JSON_DEPTH:
        message = f"nested deeper than {MAX_JSON_DEPTH} levels"
        raise Problem.field("body", message, 400)
    try:
        document = json.loads(body)
    except ValueError as exc:
        raise Problem.field("body", "not valid JSON", 400, detail=f"body: not valid JSON ({exc})") from None
    if not isinstance(document, dict):
        message = f"a JSON object is required, not {type(document).__name__.replace('dict', 'object')}"
        raise Problem.field("body", message)
    return document


ESCAPED_NUL = re.compile(rb"(?<!\\)\\u0000")
MAX_JSON_DEPTH = 32  # a scenario is 4 deep, a sweep 6: anything deeper is an attack on the parser


def json_depth(body: bytes) -> int:
    """Deepest nesting of brackets outside strings, found without parsing (the parser recurses)."""
    if body.count(b"[") + body.count(b"{") <= MAX_JSON_DEPTH:
        return 0  # cannot be deeper: the usual case, without the scan
    depth = deepest = 0
    in_string = escaped = False
    for byte in body:
        if in_string:
            if escaped:
                escaped = False
            elif byte == 0x5C:  # backslash
                escaped = True
            elif byte == 0x22:
                in_string = False
        elif byte == 0x22:
            in_string = True
        elif byte in (0x5B, 0x7B):
            depth += 1
            deepest = max(deepest, depth)
            if deepest > MAX_JSON_DEPTH:
                return deepest
        elif byte in (0x5D, 0x7D):
            depth -= 1
    return deepest


def admit(factory: Factory, caller: Caller, settings: Settings, jobs: int, priority: int = 0) -> None:
    """Refuse a submission of ``jobs`` jobs the caller may not make: a priority above
    BENCH_MAX_USER_PRIORITY without being an admin (422), or more unfinished jobs than
    BENCH_MAX_QUEUED_PER_KEY (429).  Every path that queues work calls it."""
    if priority > settings.max_user_priority and not caller.admin:
        message = f"{priority} is above {settings.max_user_priority}, which only an admin may exceed"
        raise Problem.field("priority", message)
    queued = queue.unfinished(factory, caller.id)
    if queued + jobs > settings.max_queued_per_key:
        raise Problem(429, f"this key has {queued} jobs queued or running and asks for {jobs} more; the limit is "
                           f"{settings.max_queued_per_key}", headers={"Retry-After": "10"})


def admit_upload(factory: Factory, caller: Caller, settings: Settings, size: int) -> None:
    """Refuse an upload of ``size`` bytes that would take the caller's team past
    BENCH_MAX_TEAM_UPLOAD_BYTES (413): what its unfinished jobs' uploads hold, and this one."""
    held = queue.held_uploads(factory, caller.team)
    if held + size > settings.max_team_upload_bytes:
        raise Problem(413, f"this team's unfinished jobs hold {held} bytes of uploads; with this one's {size} they "
                           f"would pass the team's quota of {settings.max_team_upload_bytes} bytes (an upload is "
                           f"dropped once its job has finished: wait for them, or cancel some)")


def check_callback(callback_url: str | None, settings: Settings) -> None:
    """Refuse a callback URL this server will not call (422): callbacks are off without a secret,
    and go to public addresses only (resolved now, and again when sent; docs/security.md) on the
    ports of BENCH_WEBHOOK_PORTS.  It
    resolves a name: call it off the event loop."""
    if not callback_url:
        return
    message = None
    if not settings.webhook_secret:
        message = "this server signs no webhooks (BENCH_WEBHOOK_SECRET is unset): callbacks are off"
    else:
        message = url_refusal(callback_url, settings.webhook_allow_private, settings.webhook_ports)
    if message:
        raise Problem.field("callback_url", message)


# A signals file holds at most 25 channels and two per ball (up to 64 balls): 153, and ``time``.
# A longer list repeats names or asks for ones no file has; each name costs a read of its entry.
MAX_CHANNELS = 200


def channel_selection(channels: str | None = Query(
        None, description=f"comma-separated channel names (at most {MAX_CHANNELS}; repeats are dropped); "
        "default: every channel")) -> list[str] | None:
    """The ``channels`` query parameter as a list of distinct names in the given order, without
    ``time`` (which every download has); None: every channel.  More than MAX_CHANNELS names,
    repeats counted, is a 422 naming ``channels``: the cost of a download is bounded before any
    entry is read."""
    if not channels:
        return None
    names = [c for c in channels.split(",") if c]
    if len(names) > MAX_CHANNELS:
        raise Problem.field("channels", f"{len(names)} names; at most {MAX_CHANNELS} may be asked for")
    return [c for c in dict.fromkeys(names) if c != "time"]


ChannelsDep = Annotated[list[str] | None, Depends(channel_selection)]


class JobFilter:
    """The filters of a job listing (and of a dataset of jobs), as query parameters; ``filters``
    is the service's :class:`~app.jobs.service.JobFilters` (the bearing made canonical)."""

    def __init__(self, tag: str | None = None,
                 defect: str | None = Query(None, pattern="^(outer|inner|ball|none|mixed)$",
                                            description="where a simulation's defects are: outer, inner or ball "
                                            "(every defect there), none (a healthy bearing), mixed (several "
                                            "locations)"),
                 bearing: str | None = Query(None, max_length=50, description="catalog designation; paper also "
                                             "finds scenarios without one, whose default bearing is the paper's")):
        self.tag, self.defect, self.bearing = tag, defect, bearing
        designation = None
        if bearing:
            try:
                designation = lookup_bearing(bearing).designation
            except KeyError as exc:
                raise Problem.field("bearing", exc.args[0], detail=exc.args[0]) from None
        self.filters = JobFilters(tag=tag, defect=defect, bearing=designation)  # type: ignore[arg-type]
