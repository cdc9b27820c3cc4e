"""Security headers on every HTTP response.

Pages, API answers and downloads carry patient data, so they are not stored by browsers
or proxies (``Cache-Control: no-store``) unless the route chose its own caching (static
files, the viewer's bundled client).
"""

from __future__ import annotations

from typing import Any

__all__ = ["SecurityHeadersMiddleware"]

_FIXED = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"same-origin"),
    (b"x-frame-options", b"SAMEORIGIN"),  # the 3D viewer is a same-origin iframe
]


class SecurityHeadersMiddleware:
    """Pure ASGI middleware adding the headers above."""

    def __init__(self, app: Any) -> None:
        self.app = app

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        static = scope.get("path", "").startswith("/static/")

        async def send_wrapper(message: Any) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in _FIXED if k not in names]
                if not static and b"cache-control" not in names:
                    headers.append((b"cache-control", b"no-store"))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_wrapper)
