"""API keys: a random secret shown once, stored as its SHA-256 hash.

A key has a name, unique among the unrevoked keys of its team (``uq_api_keys_team_name``,
migration 0012): names are not unique across teams, so a key is revoked by its id or by its name
*within a team*, never by a name alone.  Every path that makes or revokes a key goes through
:func:`create_key` and :func:`revoke_key`, which apply the rules below and refuse with
:class:`KeyRefused` naming the field.
"""

from __future__ import annotations

import hashlib
import re
import secrets
import uuid
from datetime import datetime

from sqlalchemy import or_, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app.store.db import transaction, utcnow
from app.store.models import ApiKey

PREFIX = "bk_"
DEFAULT_TEAM = "default"
MAX_NAME_LENGTH = 100
TEAM_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")
# What ``keys list`` prints as a key's id; a name of this form would be taken for an id by ``keys revoke``.
ID_PATTERN = re.compile(r"[0-9a-f]{32}")


class KeyRefused(ValueError):
    """A key that may not be created or revoked as asked; ``field`` names the input at fault
    (``name``, ``team``, ``expires``)."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


class KeyNotFound(LookupError):
    """No unrevoked key matches."""


def hash_secret(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def check_name(name: str) -> str:
    """``name`` if it may name a key, else :class:`KeyRefused` (``name``).

    A name is printed by ``keys list`` and typed to ``keys revoke``: 1 to MAX_NAME_LENGTH
    printable characters (no control or format characters such as ESC or a right-to-left
    override, which would rewrite the terminal or the line it is printed on), not blank, without
    leading or trailing spaces (``"alice "`` would look like ``"alice"``), and not of the form of
    a key id."""
    if not name or not name.strip():
        raise KeyRefused("name", "a key needs a name that is not empty or blank")
    if len(name) > MAX_NAME_LENGTH:
        raise KeyRefused("name", f"a key name has at most {MAX_NAME_LENGTH} characters, not {len(name)}")
    if not name.isprintable():
        raise KeyRefused("name", f"{name!r}: a key name may not hold control or other non-printing characters")
    if name != name.strip():
        raise KeyRefused("name", f"{name!r}: a key name may not begin or end with spaces")
    if ID_PATTERN.fullmatch(name):
        raise KeyRefused("name", f"{name!r}: 32 hexadecimal digits are a key id, not a name")
    return name


def check_team(team: str) -> str:
    """``team`` if it may name a team, else :class:`KeyRefused` (``team``)."""
    if not TEAM_PATTERN.fullmatch(team):
        raise KeyRefused("team", f"{team!r}: a team name is 1-100 letters, digits, '_', '.' or '-'")
    return team


def printable(text: str) -> str:
    """``text`` with every non-printing character escaped (``\\x1b``), for a terminal: a name
    stored before migration 0012 may hold anything."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode("ascii") for c in text)


def create_key(factory: sessionmaker[Session], name: str, admin: bool = False, team: str = DEFAULT_TEAM,
               expires_at: datetime | None = None) -> tuple[ApiKey, str]:
    """A new key of ``team``, valid until ``expires_at`` (naive UTC; None: until revoked).

    Returns
    -------
    (row, secret)
        The secret is not stored and cannot be shown again.

    Raises
    ------
    KeyRefused
        A name or team :func:`check_name` / :func:`check_team` refuse, an ``expires_at`` that is
        not in the future, or a name the team's unrevoked keys already use.
    """
    check_name(name)
    check_team(team)
    now = utcnow()
    if expires_at is not None and expires_at <= now:
        raise KeyRefused("expires", f"{expires_at.isoformat(timespec='minutes')}Z is not in the future: a key "
                                    f"would be born expired")
    secret = PREFIX + secrets.token_urlsafe(32)
    key = ApiKey(id=uuid.uuid4().hex, name=name, key_hash=hash_secret(secret), admin=admin, created_at=now,
                 team=team, expires_at=expires_at)
    try:
        with transaction(factory) as session:
            taken = session.scalar(select(ApiKey.id).where(ApiKey.team == team, ApiKey.name == name,
                                                           ApiKey.revoked_at.is_(None)))
            if taken is not None:
                raise KeyRefused("name", f"team {team!r} already has a key named {name!r} ({taken}); revoke it "
                                         f"first or choose another name")
            session.add(key)
    except IntegrityError:  # another process created the same name meanwhile: the constraint holds
        raise KeyRefused("name", f"team {team!r} already has a key named {name!r}") from None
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


def revoke_key(factory: sessionmaker[Session], name_or_id: str, team: str | None = None) -> ApiKey:
    """Revoke one unrevoked key: the one with the id ``name_or_id`` (in any team, or in ``team``
    if it is given), else the one named ``name_or_id`` in ``team`` (default: the default team).

    Returns the revoked key; raises :class:`KeyNotFound` if none matches.  A name alone never
    reaches another team's key of the same name."""
    with transaction(factory) as session:
        by_id = session.get(ApiKey, name_or_id)
        if by_id is not None and by_id.revoked_at is None and team in (None, by_id.team):
            key = by_id
        else:
            team = team or DEFAULT_TEAM
            key = session.scalar(select(ApiKey).where(ApiKey.team == team, ApiKey.name == name_or_id,
                                                      ApiKey.revoked_at.is_(None)))
            if key is None:
                raise KeyNotFound(f"no unrevoked key with the id {name_or_id!r}, nor named {name_or_id!r} "
                                  f"in team {team!r}")
        # Guarded by revoked_at: of two concurrent revocations, one revokes and the other finds none.
        if not session.execute(update(ApiKey).where(ApiKey.id == key.id, ApiKey.revoked_at.is_(None))
                               .values(revoked_at=utcnow())).rowcount:
            raise KeyNotFound(f"key {key.id} was revoked meanwhile")
        session.expunge(key)
    return key
