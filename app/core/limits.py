"""Request body limits, enforced before anything reads the body, and a guard that keeps
the keep-alive connection usable after an unexpected error.

Limits: 1 MiB for every route, except the documented uploads, which get their own limit
plus a little room so that the route itself answers with its specific message: the
archive imports (2 MiB file, JSON/CSV or a form), the activity and cup pages' CSV
(2 MiB) and the batch upload (20 MB CSV/XLSX).
An announced ``Content-Length`` above the limit is answered 413 at once, without reading
a byte; a chunked body is counted as it arrives and refused as soon as it passes the
limit, so a 50 MB body is never read in full. The 413 is sent by the middleware itself,
whoever reads the body (a route, or a middleware inside this one), and the reader then
sees a disconnected client: the answer does not depend on the order of the middleware.
"""

from __future__ import annotations

import json
import logging
import re
import traceback
from collections.abc import Callable
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.core.numbers import whole_number

__all__ = ["BodyLimitMiddleware", "KeepAliveGuard", "body_limit", "body_limit_message",
           "install",
           "DEFAULT_LIMIT"]

_log = logging.getLogger("hipstress.app")

MiB = 1024 * 1024
#: Limit of every request body without a documented larger one.
DEFAULT_LIMIT = 1 * MiB
#: Room for the multipart envelope and the other form fields of an upload.
_ROOM = 256 * 1024


def _rules() -> list[tuple[re.Pattern[str], int]]:
    # Imported lazily: the services import the models, which this module must not need.
    from app.services.activity import MAX_UPLOAD_BYTES
    from app.services.archive import MAX_FILE_BYTES
    from app.services.batch import MAX_BYTES

    return [
        (re.compile(r"^/api/v1/(analyses|patients)/import/?$"), MAX_FILE_BYTES + _ROOM),
        (re.compile(r"^/patients/[^/]+/import/?$"), MAX_FILE_BYTES + _ROOM),
        (re.compile(r"^/batch/?$"), MAX_BYTES + _ROOM),
        (re.compile(r"^/research/(activity|cup)/?$"), MAX_UPLOAD_BYTES + _ROOM),
    ]


_RULES: list[tuple[re.Pattern[str], int]] | None = None


def body_limit(path: str) -> int:
    """The largest request body accepted on ``path``, in bytes."""
    global _RULES
    if _RULES is None:
        _RULES = _rules()
    for pattern, limit in _RULES:
        if pattern.match(path):
            return limit
    return DEFAULT_LIMIT


def _human(n: int) -> str:
    return f"{n / MiB:.2g} MiB" if n >= MiB else f"{n // 1024} KiB"


def body_limit_message(limit: int) -> str:
    return f"the request body is larger than the limit of {_human(limit)} for this route"


class BodyLimitMiddleware:
    """413 for a body above :func:`body_limit` of its path (pure ASGI, no buffering)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = body_limit(scope.get("path", ""))
        length = None
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                n = whole_number(value.decode("latin-1"))
                length = -1 if n is None else n
        if length is not None and (length < 0 or length > limit):
            if length < 0:
                await _send_json(send, 400, "invalid Content-Length header")
            else:
                await _send_json(send, 413, body_limit_message(limit))
            return

        state = {"received": 0, "refused": False, "started": False}

        async def limited_receive() -> Message:
            if state["refused"]:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                state["received"] += len(message.get("body", b""))
                if state["received"] > limit:
                    # Answered here, not raised: a middleware that reads the body before
                    # the routes (Idempotency-Key) sits outside the app's exception
                    # handling, where a raised 413 became a 500. The reader sees the
                    # client gone and stops; whatever it answers is dropped.
                    state["refused"] = True
                    if not state["started"]:
                        state["started"] = True
                        await _send_json(send, 413, body_limit_message(limit))
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            if state["refused"]:
                return
            if message["type"] == "http.response.start":
                state["started"] = True
            await send(message)

        try:
            await self.app(scope, limited_receive, guarded_send)
        except Exception:
            if not state["refused"]:
                raise
            # the reader's complaint about the cut body (ClientDisconnect, ...): answered


async def _send_json(send: Send, status: int, detail: str) -> None:
    body = json.dumps({"detail": detail}).encode()
    await send({"type": "http.response.start", "status": status, "headers": [
        (b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
        # The unread body is still on the wire: this connection cannot carry another request.
        (b"connection", b"close"),
    ]})
    await send({"type": "http.response.body", "body": body})


class KeepAliveGuard:
    """Outermost wrapper: Starlette re-raises an unexpected error after its 500 was sent,
    and uvicorn then closes the connection; here the error is logged (type and stack,
    not the message, which may quote a patient's values) and the connection stays
    usable for the client's next request."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        done = False

        async def tracking_send(message: Message) -> None:
            nonlocal done
            await send(message)
            if message["type"] == "http.response.body" and not message.get("more_body"):
                done = True

        try:
            await self.app(scope, receive, tracking_send)
        except Exception as exc:
            if not done:
                raise
            route = getattr(scope.get("route"), "path", "<unmatched>")
            _log.error("unhandled error (answered 500)", extra={
                "route": route, "method": scope.get("method"),
                "error": type(exc).__name__,
                "stack": "".join(traceback.format_tb(exc.__traceback__))})


def install(app: Any) -> None:
    """Add :class:`BodyLimitMiddleware` (outermost of the app's middleware) and wrap the
    whole stack, Starlette's error middleware included, in :class:`KeepAliveGuard`."""
    app.add_middleware(BodyLimitMiddleware)
    build: Callable[[], ASGIApp] = app.build_middleware_stack
    app.build_middleware_stack = lambda: KeepAliveGuard(build())
