"""Dependencies of the routes: the session factory and the caller's identity."""

from __future__ import annotations

from dataclasses import dataclass

from fastapi import Header, Request
from sqlalchemy.orm import Session, sessionmaker

from app.api.problems import Problem
from app.auth.keys import find_key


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
