"""``Idempotency-Key`` for every POST under ``/api/``: a resend returns the first response.

An ASGI middleware, so that no route needs to know about it. For a POST under ``/api/``
with the header ``Idempotency-Key`` (1–255 visible ASCII characters) from an
authenticated caller:

- the first request is recorded (user, key, SHA-256 of method, path, query and body) in
  the table ``idempotency_keys`` *before* the route runs, then its response (status,
  content type, ``Location``, body) in the same transaction as what the route stored
  (:class:`IdempotencyMiddleware`), so that no crash can separate the two;
- a resend with the same key and the same request gets that response again (header
  ``Idempotent-Replayed: true``) and the route does not run: nothing new is created;
- the same key with a different request is refused with 422;
- a resend while the first is still running gets 409 with ``Retry-After: 1`` (the unique
  key (user, key) in the database decides which of two simultaneous requests runs, across
  processes and on SQLite and PostgreSQL alike);
- a request answered 5xx stores nothing (its transaction is rolled back), and its key is
  released: the client may retry;
- keys expire :data:`TTL` (24 h) after the first request; a record left "processing" by
  a crashed process is taken over after :data:`STALE`.

The body is read up to the route's limit (:func:`app.core.limits.body_limit`): a larger
one is answered 413 and claims nothing, whichever of the two middlewares is outside.

Requests without the header, or without valid credentials (the route answers 401), pass
through untouched.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
from dataclasses import dataclass
from datetime import timedelta
from typing import Any

from sqlalchemy import delete, select, update
from sqlalchemy.exc import IntegrityError
from starlette.concurrency import run_in_threadpool
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.core.db import HeldCommits, holding_commits
from app.core.limits import body_limit, body_limit_message
from app.models import IdempotencyKey, utcnow

__all__ = ["IdempotencyMiddleware", "TTL", "STALE", "HEADER", "request_digest"]

HEADER = "idempotency-key"
#: How long a key is remembered after its first request.
TTL = timedelta(hours=24)
#: A request still "processing" after this long is taken to have died with its process.
STALE = timedelta(minutes=5)
_KEY_RE = re.compile(r"^[\x21-\x7e]{1,255}$")


def _json(status: int, detail: str, headers: dict[str, str] | None = None
          ) -> tuple[int, list[tuple[bytes, bytes]], bytes]:
    hdrs = [(b"content-type", b"application/json")]
    hdrs += [(k.encode(), v.encode()) for k, v in (headers or {}).items()]
    return status, hdrs, json.dumps({"detail": detail}).encode()


class IdempotencyMiddleware:
    """ASGI middleware; install inside the session middleware (it reads the session
    cookie of browser callers) and outside nothing else it depends on.

    Every POST under ``/api/`` (with a key or without) runs with its database commits
    held (:func:`app.core.db.holding_commits`): the route's transaction is committed here,
    once the response has been produced in full, and not at all when it is a 5xx (an
    exception, or a response that could not be serialised). With a key, the response is
    written into the key's row *in that same transaction*, so the record and the answer
    to a resend are stored together or not at all — a crash at any moment leaves either
    both (a resend gets the first response) or neither (a resend runs the request again).
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        # Fault injection for the crash tests (only with HIPSTRESS_ENVIRONMENT=test): the
        # process kills itself right after committing a request to this path.
        self._kill_after = (os.environ.get("HIPSTRESS_TEST_SIGKILL_AFTER_COMMIT") or None
                            if os.environ.get("HIPSTRESS_ENVIRONMENT") == "test" else None)

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (scope["type"] != "http" or scope["method"] != "POST"
                or not scope["path"].startswith("/api/")):
            await self.app(scope, receive, send)
            return
        raw = dict(scope["headers"]).get(HEADER.encode())
        if raw is None:
            await self._held(scope, receive, send, None)
            return
        key = raw.decode("latin-1")
        if not _KEY_RE.match(key):
            await _send(send, *_json(422, "Idempotency-Key must be 1 to 255 visible ASCII "
                                          "characters"))
            return
        limit = body_limit(scope["path"])
        body, complete = await _read_body(receive, limit)
        if len(body) > limit:  # this middleware may sit outside the body limit's
            await _send(send, *_json(413, body_limit_message(limit)))
            return
        if not complete:  # the client is gone, or the body limit refused the body:
            return        # nothing to claim, run or answer
        replay = _replaying(receive, body, complete)
        db = scope["app"].state.db
        user_id = await run_in_threadpool(_user_id, db, scope)
        if user_id is None:  # the route answers 401
            await self.app(scope, replay, send)
            return
        digest = request_digest(scope["method"], scope["path"],
                                scope.get("query_string", b""), body)
        verdict = await run_in_threadpool(_claim, db, user_id, key, digest)
        if verdict is not None:
            await _send(send, *verdict)
            return
        await self._held(scope, replay, send, (user_id, key))

    async def _held(self, scope: Scope, receive: Receive, send: Send,
                    claim: tuple[int, str] | None) -> None:
        """Run the route with its commits held; commit (with the key's response) and
        then send, or roll back on a 5xx (releasing the key: nothing was stored)."""
        db = scope["app"].state.db
        # The response is held back until it is committed, so that a client never sees
        # a success that was not stored (and a resend right after it gets the replay).
        messages: list[Message] = []

        async def capture(message: Message) -> None:
            messages.append(message)

        with holding_commits() as held:
            try:
                await self.app(scope, receive, capture)
            except BaseException:
                await run_in_threadpool(_abandon, db, held, claim)
                raise
            start = next((m for m in messages if m["type"] == "http.response.start"), None)
            status = None if start is None else int(start["status"])
            if status is None or status >= 500:
                await run_in_threadpool(_abandon, db, held, claim)
            else:
                hdrs = {k.lower(): v for k, v in start["headers"]} if start else {}
                reply = _Reply(status,
                               hdrs.get(b"content-type", b"").decode("latin-1") or None,
                               hdrs.get(b"location", b"").decode("latin-1") or None,
                               b"".join(m.get("body", b"") for m in messages
                                        if m["type"] == "http.response.body"))
                await run_in_threadpool(_commit, db, held, claim, reply)
                if self._kill_after is not None and scope["path"] == self._kill_after:
                    os.kill(os.getpid(), signal.SIGKILL)
        for message in messages:
            await send(message)


def request_digest(method: str, path: str, query: bytes, body: bytes) -> str:
    """SHA-256 (hex) identifying a request: what must match for a replay."""
    return hashlib.sha256(b"\0".join([method.encode(), path.encode(), query, body])
                          ).hexdigest()


async def _read_body(receive: Receive, limit: int) -> tuple[bytes, bool]:
    """The body and whether it arrived whole; reading stops once past ``limit``."""
    chunks: list[bytes] = []
    size = 0
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            return b"".join(chunks), False
        chunk = message.get("body", b"")
        chunks.append(chunk)
        size += len(chunk)
        if size > limit:
            return b"".join(chunks), False
        if not message.get("more_body", False):
            return b"".join(chunks), True


def _replaying(receive: Receive, body: bytes, complete: bool) -> Receive:
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            if complete:
                return {"type": "http.request", "body": body, "more_body": False}
            return {"type": "http.disconnect"}
        return await receive()  # the route waits for a disconnect, if at all

    return replay


async def _send(send: Send, status: int, headers: list[tuple[bytes, bytes]],
                body: bytes) -> None:
    headers = [*headers, (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


def _user_id(db: Any, scope: Scope) -> int | None:
    from starlette.requests import Request

    from app.api.deps import user_from_connection

    with db.session() as session:
        user = user_from_connection(Request(scope), session)
        uid = None if user is None else int(user.id)
        session.commit()  # an API key's last use is recorded on lookup
        return uid


def _claim(db: Any, user_id: int, key: str, digest: str
           ) -> tuple[int, list[tuple[bytes, bytes]], bytes] | None:
    """Record the key as processing (None: go ahead), or the response to send instead."""
    now = utcnow()
    with db.session() as session:
        session.execute(delete(IdempotencyKey).where(IdempotencyKey.expires_at < now))
        session.add(IdempotencyKey(user_id=user_id, key=key, request_hash=digest,
                                   created_at=now, expires_at=now + TTL))
        try:
            session.flush()  # the unique (user, key) decides between simultaneous requests
        except IntegrityError:
            session.rollback()
        else:
            session.commit()
            return None
        row = session.scalar(select(IdempotencyKey).where(
            IdempotencyKey.user_id == user_id, IdempotencyKey.key == key))
        if row is None:  # released (5xx) meanwhile: the client may simply retry
            return _json(409, "a request with this Idempotency-Key has just failed; retry",
                         {"Retry-After": "1"})
        if row.request_hash != digest:
            return _json(422, "this Idempotency-Key was used for a different request "
                              "(method, path or body); use a new key for a new request")
        if row.status_code is None:
            if row.created_at < now - STALE:
                row.created_at = now
                row.expires_at = now + TTL
                session.commit()
                return None
            return _json(409, "a request with this Idempotency-Key is still being "
                              "processed; retry shortly", {"Retry-After": "1"})
        headers = [(b"idempotent-replayed", b"true")]
        if row.content_type:
            headers.append((b"content-type", row.content_type.encode("latin-1")))
        if row.location:
            headers.append((b"location", row.location.encode("latin-1")))
        return row.status_code, headers, row.body or b""


@dataclass(frozen=True)
class _Reply:
    status: int
    content_type: str | None
    location: str | None
    body: bytes


def _commit(db: Any, held: HeldCommits, claim: tuple[int, str] | None, reply: _Reply
            ) -> None:
    """Commit the request's work; with a key, its response in the same transaction."""
    if claim is None:
        held.commit()
        return
    user_id, key = claim
    if not held.sessions:  # the route wrote nothing (a computation): the key alone
        held.add(db.session())
    session = held.sessions[0]
    session.execute(update(IdempotencyKey)
                    .where(IdempotencyKey.user_id == user_id, IdempotencyKey.key == key)
                    .values(status_code=reply.status, content_type=reply.content_type,
                            location=reply.location, body=reply.body)
                    .execution_options(synchronize_session=False))
    held.commit()


def _abandon(db: Any, held: HeldCommits, claim: tuple[int, str] | None) -> None:
    """Discard the request's work and release its key (nothing was stored, so a retry
    may run it again)."""
    held.rollback()
    if claim is not None:
        _release(db, *claim)


def _release(db: Any, user_id: int, key: str) -> None:
    with db.session() as session:
        session.execute(delete(IdempotencyKey).where(
            IdempotencyKey.user_id == user_id, IdempotencyKey.key == key,
            IdempotencyKey.status_code.is_(None)))
        session.commit()
