"""API keys: a random secret shown once, stored as its SHA-256 hash."""

from __future__ import annotations

import hashlib
import secrets
import uuid
from datetime import datetime

from sqlalchemy import or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from app.store.db import transaction, utcnow
from app.store.models import ApiKey

PREFIX = "bk_"


def hash_secret(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


DEFAULT_TEAM = "default"


def create_key(factory: sessionmaker[Session], name: str, admin: bool = False, team: str = DEFAULT_TEAM,
               expires_at: datetime | None = None) -> tuple[ApiKey, str]:
    """A new key of ``team``, valid until ``expires_at`` (naive UTC; None: until revoked); returns
    (row, secret).  The secret is not stored and cannot be shown again."""
    secret = PREFIX + secrets.token_urlsafe(32)
    with transaction(factory) as session:
        key = ApiKey(id=uuid.uuid4().hex, name=name, key_hash=hash_secret(secret), admin=admin, created_at=utcnow(),
                     team=team, expires_at=expires_at)
        session.add(key)
    return key, secret


def find_key(factory: sessionmaker[Session], secret: str) -> ApiKey | None:
    """The key of ``secret`` if it is valid now: not revoked, not expired."""
    now = utcnow()
    with factory() as session:
        return session.scalar(select(ApiKey).where(
            ApiKey.key_hash == hash_secret(secret), ApiKey.revoked_at.is_(None),
            or_(ApiKey.expires_at.is_(None), ApiKey.expires_at > now)))


def list_keys(factory: sessionmaker[Session]) -> list[ApiKey]:
    """Every key, revoked and expired ones included (oldest first)."""
    with factory() as session:
        return list(session.scalars(select(ApiKey).order_by(ApiKey.created_at, ApiKey.id)))


def revoke_keys(factory: sessionmaker[Session], name_or_id: str) -> int:
    """Revoke the valid keys named ``name_or_id`` (or with that id); returns how many."""
    with transaction(factory) as session:
        return session.execute(update(ApiKey).where(
            or_(ApiKey.name == name_or_id, ApiKey.id == name_or_id), ApiKey.revoked_at.is_(None))
            .values(revoked_at=utcnow())).rowcount
