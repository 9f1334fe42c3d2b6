"""API keys: a random secret shown once, stored as its SHA-256 hash."""

from __future__ import annotations

import hashlib
import secrets
import uuid

from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from app.store.db import transaction, utcnow
from app.store.models import ApiKey

PREFIX = "bk_"


def hash_secret(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def create_key(factory: sessionmaker[Session], name: str, admin: bool = False) -> tuple[ApiKey, str]:
    """A new key; returns (row, secret).  The secret is not stored and cannot be shown again."""
    secret = PREFIX + secrets.token_urlsafe(32)
    with transaction(factory) as session:
        key = ApiKey(id=uuid.uuid4().hex, name=name, key_hash=hash_secret(secret), admin=admin, created_at=utcnow())
        session.add(key)
    return key, secret


def find_key(factory: sessionmaker[Session], secret: str) -> ApiKey | None:
    with factory() as session:
        return session.scalar(select(ApiKey).where(ApiKey.key_hash == hash_secret(secret)))
