"""A short-lived, per-process cache of API key → service user.

Resolving a key costs a hashed lookup joined to its user on every request (0.45 ms of
server CPU measured, and on PostgreSQL a thread hand-off and a round trip). A hospital
system sends many requests with the same key, so the answer is kept for
``Settings.api_key_cache_s`` seconds (5 by default).

Revocation and deactivation are honoured

- at once in the process that makes them: a flush that changes an ``ApiKey`` or a service
  ``User`` clears the cache, and so does its commit (:func:`install`);
- within ``api_key_cache_s`` seconds in every other process (other uvicorn workers, the
  CLI's ``api-keys revoke``): an entry is never used after it expires.

The cache holds column values, not ORM objects: each request gets its own ``User``
instance attached to its own session (no SQL), so requests never share mutable state.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from sqlalchemy import event, inspect
from sqlalchemy.orm import Session, make_transient_to_detached, sessionmaker
from sqlalchemy.orm.instrumentation import manager_of_class

from app.models import ApiKey, User

__all__ = ["ApiKeyCache", "install"]

#: User columns copied into an entry (every column: the request may read any of them).
_COLUMNS = tuple(c.key for c in inspect(User).column_attrs)


class ApiKeyCache:
    """Key hash → the service user's column values, for ``ttl_s`` seconds.

    Parameters
    ----------
    ttl_s : float
        Longest time [s] an entry is used; 0 disables the cache.
    """

    def __init__(self, ttl_s: float) -> None:
        self.ttl_s = float(ttl_s)
        self._entries: dict[str, tuple[float, dict[str, Any]]] = {}
        self._lock = threading.Lock()
        #: Bumped by :meth:`invalidate`; an answer read from the database before an
        #: invalidation is not stored after it (it may predate the revocation).
        self.generation = 0

    def get(self, session: Session, key_hash: str) -> User | None:
        """The cached user of ``key_hash`` attached to ``session``, or ``None`` on a miss
        (no entry or an expired one)."""
        entry = self._entries.get(key_hash)
        if entry is None or entry[0] <= time.monotonic():
            return None
        values = entry[1]
        existing = session.identity_map.get((User, (values["id"],), None))
        if existing is not None:
            return existing
        # As SQLAlchemy's loader builds a row's object: no constructor, no events.
        user: User = manager_of_class(User).new_instance()
        user.__dict__.update(values)
        make_transient_to_detached(user)  # loaded state, no pending changes
        session.add(user)  # persistent in this session without a query
        return user

    def put(self, key_hash: str, user: User, generation: int) -> None:
        """Remember ``user`` for ``key_hash``, unless the cache was invalidated since
        ``generation`` was read (then the answer may be stale)."""
        if self.ttl_s <= 0:
            return
        values = {k: user.__dict__[k] for k in _COLUMNS if k in user.__dict__}
        if "id" not in values:
            return
        with self._lock:
            if generation != self.generation:
                return
            if len(self._entries) > 10_000:  # bounded: keys are few, forged ones never stored
                self._entries.clear()
            self._entries[key_hash] = (time.monotonic() + self.ttl_s, values)

    def invalidate(self) -> None:
        """Forget every entry (a key or a service account changed)."""
        with self._lock:
            self.generation += 1
            self._entries.clear()


def _touches_keys(session: Session) -> bool:
    for obj in (*session.dirty, *session.deleted):
        if isinstance(obj, ApiKey) or (isinstance(obj, User) and obj.is_service):
            return True
    return False


def install(cache: ApiKeyCache, factory: sessionmaker[Session]) -> None:
    """Clear ``cache`` whenever a session of ``factory`` changes an API key or a service
    account: at the flush (so no request of this process uses the old entry from then
    on) and again at the commit (so no entry read before the commit survives it)."""

    def after_flush(session: Session, _ctx: Any) -> None:
        if _touches_keys(session):
            session.info["_api_keys_changed"] = True
            cache.invalidate()

    def after_commit(session: Session) -> None:
        if session.info.pop("_api_keys_changed", False):
            cache.invalidate()

    event.listen(factory, "after_flush", after_flush)
    event.listen(factory, "after_commit", after_commit)
