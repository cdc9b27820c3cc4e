"""Typed FastAPI dependencies: database session and the authenticated user.

- :data:`SessionDep` — one SQLAlchemy session per request.
- :data:`CurrentUser` — the caller of an API route: an API key (``X-API-Key: <key>`` or
  ``Authorization: Bearer <key>``) or the browser's session cookie; 401 otherwise.
- :data:`PageUser` — the user of an HTML page: the session cookie, else a redirect to
  ``/login``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import Depends, Request, Security
from fastapi.requests import HTTPConnection
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from app.core.db import get_database, get_session
from app.core.security import hash_api_key
from app.models import User
from app.services.key_cache import ApiKeyCache
from app.services.users import user_for_api_key

__all__ = [
    "SessionDep",
    "CurrentUser",
    "PageUser",
    "OptionalPageUser",
    "NotAuthenticated",
    "LoginRequired",
    "PasswordChangeRequired",
    "user_from_connection",
    "SESSION_USER_KEY",
]

#: Key of the user id in the signed session cookie.
SESSION_USER_KEY = "uid"
#: Session key of the user's session epoch at login (see ``User.session_epoch``).
SESSION_EPOCH_KEY = "epoch"

SessionDep = Annotated[Session, Depends(get_session)]

#: Pages a user with a one-time password may still open.
_PASSWORD_PATHS = ("/account/password", "/logout")

_api_key_header = APIKeyHeader(name="X-API-Key", auto_error=False,
                               description="API key created by an administrator")
_bearer = HTTPBearer(auto_error=False, description="API key sent as a Bearer token")


class NotAuthenticated(Exception):
    """No valid credentials on an API route (→ 401 with ``WWW-Authenticate``)."""


class PasswordChangeRequired(Exception):
    """The user logged in with a one-time password (→ redirect to the change page)."""


class LoginRequired(Exception):
    """No valid browser session on a page (→ redirect to ``/login?next=...``)."""

    def __init__(self, next_url: str) -> None:
        super().__init__(next_url)
        self.next_url = next_url


def _session_user(conn: HTTPConnection, session: Session) -> User | None:
    if "session" not in conn.scope:
        return None
    uid = conn.session.get(SESSION_USER_KEY)
    if not isinstance(uid, int):
        return None
    user = session.get(User, uid)
    if user is None or not user.is_active or user.is_service:
        return None
    if conn.session.get(SESSION_EPOCH_KEY) != user.session_epoch:
        return None  # logged out (or password changed) since this cookie was issued
    return user


def user_from_connection(conn: HTTPConnection, session: Session) -> User | None:
    """The user behind a request or websocket: API key header, Bearer token or session
    cookie, in that order; ``None`` without valid credentials. Usable from websocket
    routes, where the security classes below are not."""
    key = conn.headers.get("x-api-key")
    if not key:
        auth = conn.headers.get("authorization", "")
        if auth[:7].lower() == "bearer ":
            key = auth[7:].strip()
    if key:
        user, remember = _cached_key_user(conn, session, key)
        return user if user is not None else remember(user_for_api_key(session, key))
    return _cookie_user(conn, session)


def _cached_key_user(conn: HTTPConnection, session: Session, key: str
                     ) -> tuple[User | None, Callable[[User | None], User | None]]:
    """The user of ``key`` from the application's cache (``app.state.api_keys``,
    :mod:`app.services.key_cache`) or ``None``, and the function that stores the answer
    of a database lookup (returning it)."""
    cache: ApiKeyCache | None = getattr(conn.app.state, "api_keys", None)
    if cache is None:
        return None, lambda u: u
    key_hash = hash_api_key(key)
    user = cache.get(session, key_hash)
    generation = cache.generation  # read before the lookup: see ApiKeyCache.put

    def remember(found: User | None) -> User | None:
        if found is not None:
            cache.put(key_hash, found, generation)
        return found

    return user, remember


def _cookie_user(conn: HTTPConnection, session: Session) -> User | None:
    """The session user outside the pages: none while a one-time password is unchanged
    (API keys are not affected; they have no password)."""
    user = _session_user(conn, session)
    return None if user is not None and user.must_change_password else user


def _remember(conn: HTTPConnection, user: User) -> User:
    # Read by the request log (id only) and by the page templates.
    state = conn.scope.setdefault("state", {})
    state["user_id"] = user.id
    state["page_user"] = user
    return user


def _released(session: Session, fn: Callable[..., User | None], *args: Any) -> User | None:
    """``fn(*args)``, then end ``session``'s read transaction: its connection
    goes back to the pool while the request waits for a worker thread (on PostgreSQL,
    holding it there starved the pool under 50 concurrent clients). Objects stay loaded
    (``expire_on_commit=False``)."""
    try:
        return fn(*args)
    finally:
        session.commit()


async def get_current_user(
    request: Request,
    session: SessionDep,
    api_key: Annotated[str | None, Security(_api_key_header)] = None,
    bearer: Annotated[HTTPAuthorizationCredentials | None, Security(_bearer)] = None,
) -> User:
    """The authenticated caller of an API route (raises :class:`NotAuthenticated`)."""
    key = api_key or (bearer.credentials if bearer is not None else None)
    db = get_database(request)
    if key:
        # A cached key needs no database work at all (no read transaction, no thread).
        user, remember = _cached_key_user(request, session, key)
        if user is None:
            user = remember(await db.run(_released, session, user_for_api_key, session,
                                         key))
    else:
        user = await db.run(_released, session, _cookie_user, request, session)
    if user is None:
        raise NotAuthenticated()
    return _remember(request, user)


async def get_page_user(request: Request, session: SessionDep) -> User:
    """The logged-in user of a page (raises :class:`LoginRequired`)."""
    user = await get_database(request).run(_released, session, _session_user, request, session)
    if user is None:
        target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
        raise LoginRequired(target)
    if user.must_change_password and request.url.path not in _PASSWORD_PATHS:
        raise PasswordChangeRequired()
    return _remember(request, user)


async def get_optional_page_user(request: Request, session: SessionDep) -> User | None:
    """The logged-in user of a page, or ``None``."""
    user = await get_database(request).run(_released, session, _session_user, request, session)
    return _remember(request, user) if user is not None else None


CurrentUser = Annotated[User, Depends(get_current_user)]
PageUser = Annotated[User, Depends(get_page_user)]
OptionalPageUser = Annotated[User | None, Depends(get_optional_page_user)]
