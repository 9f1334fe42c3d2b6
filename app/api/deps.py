"""Dependencies of the routes: the session factory, the caller's identity, the JSON body, the
job filters of listings and datasets."""

from __future__ import annotations

import json
from dataclasses import dataclass

from fastapi import Header, Query, Request
from sqlalchemy.orm import Session, sessionmaker

from app.api.problems import Problem
from app.auth.keys import find_key
from app.scenario.catalog import lookup_bearing
from app.store.models import Job

Factory = sessionmaker[Session]


@dataclass(frozen=True)
class Caller:
    id: str | None  # the API key's id (None: the single local user of an unauthenticated server)
    name: str
    admin: bool


LOCAL_USER = Caller(id=None, name="local", admin=True)


def get_factory(request: Request) -> sessionmaker[Session]:
    return request.app.state.factory


def get_caller(request: Request, authorization: str | None = Header(None)) -> Caller:
    if not request.app.state.auth:
        return LOCAL_USER
    if not authorization or not authorization.lower().startswith("bearer "):
        raise Problem(401, "an API key is required: Authorization: Bearer <key> (bench keys create NAME)",
                      headers={"WWW-Authenticate": "Bearer"})
    key = find_key(request.app.state.factory, authorization[7:].strip())
    if key is None:
        raise Problem(401, "unknown API key", headers={"WWW-Authenticate": "Bearer"})
    return Caller(id=key.id, name=key.name, admin=key.admin)


JSON_TYPES = ("application/json", "application/problem+json")


async def read_json_body(request: Request, settings) -> object:
    """The request body as JSON: 413 over the size limit, 415 for another content type, 400 if not JSON."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > settings.max_request_bytes:
        raise Problem(413, f"the request has {declared} bytes; the limit is {settings.max_request_bytes}")
    body = await request.body()
    if len(body) > settings.max_request_bytes:
        raise Problem(413, f"the request has {len(body)} bytes; the limit is {settings.max_request_bytes}")
    content_type = request.headers.get("content-type", "application/json").split(";")[0].strip().lower()
    if body and content_type not in JSON_TYPES:
        raise Problem(415, f"the body must be application/json, not {content_type}")
    try:
        return json.loads(body or b"{}")
    except ValueError as exc:
        raise Problem(400, f"body: not valid JSON ({exc})", [{"field": "body", "message": "not valid JSON"}]) from None


def refuse_callback_without_secret(callback_url: str | None, settings) -> None:
    if callback_url and not settings.webhook_secret:
        message = "this server signs no webhooks (BENCH_WEBHOOK_SECRET is unset): callbacks are off"
        raise Problem(422, f"callback_url: {message}", [{"field": "callback_url", "message": message}])


class JobFilter:
    """The filters of a job listing (and of a dataset of jobs), as query parameters."""

    def __init__(self, tag: str | None = None,
                 defect: str | None = Query(None, pattern="^(outer|inner|ball|none)$",
                                            description="defect location, or none for healthy bearings"),
                 bearing: str | None = Query(None, max_length=50, description="catalog designation")):
        self.tag, self.defect, self.bearing = tag, defect, bearing

    def apply(self, query):
        # The scenario is stored as canonical JSON (compact, sorted keys), so fields match as text.
        if self.defect == "none":
            query = query.where(Job.scenario.contains('"defects":[]'))
        elif self.defect:
            query = query.where(Job.scenario.contains(f'"location":"{self.defect}"'))
        if self.bearing:
            try:
                designation = lookup_bearing(self.bearing).designation
            except KeyError as exc:
                raise Problem(422, exc.args[0], [{"field": "bearing", "message": exc.args[0]}]) from None
            query = query.where(Job.scenario.contains(f'"designation":"{designation}"'))
        if self.tag:
            query = query.where(Job.tags.contains(json.dumps(self.tag), autoescape=True))
        return query
