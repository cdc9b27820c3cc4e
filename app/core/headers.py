"""Security headers on every HTTP response.

Pages, API answers and downloads carry patient data, so they are not stored by browsers
or proxies (``Cache-Control: no-store``) unless the route chose its own caching (static
files, the viewer's bundled client).
"""

from __future__ import annotations

from typing import Any

__all__ = ["SecurityHeadersMiddleware", "CONTENT_SECURITY_POLICY", "HSTS"]

#: The pages' policy: scripts only from this server (no inline scripts or handlers);
#: the 3D viewer is a same-origin iframe talking to a same-origin websocket
#: (``connect-src 'self'`` covers ws:/wss: of this origin); figures are data: URIs.
#: Inline style *attributes* stay allowed: the inline SVG figures use them. Routes with
#: their own policy (/docs with script hashes, the viewer's client) keep theirs.
CONTENT_SECURITY_POLICY = (
    b"default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
    b"img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self'; "
    b"frame-src 'self'; worker-src 'self' blob:; object-src 'none'; base-uri 'none'; "
    b"form-action 'self'; frame-ancestors 'self'")
#: Sent only when the site is served over HTTPS (setting ``hsts``; by default with Secure
#: cookies, i.e. ``cookie_secure`` or ``environment=production``).
HSTS = b"max-age=31536000; includeSubDomains"

_FIXED = [
    (b"x-content-type-options", b"nosniff"),
    (b"referrer-policy", b"same-origin"),
    (b"x-frame-options", b"SAMEORIGIN"),  # the 3D viewer is a same-origin iframe
]


class SecurityHeadersMiddleware:
    """Pure ASGI middleware adding the headers above."""

    def __init__(self, app: Any, *, hsts: bool = False) -> None:
        self.app = app
        self.fixed = [*_FIXED, (b"content-security-policy", CONTENT_SECURITY_POLICY)]
        if hsts:
            self.fixed.append((b"strict-transport-security", HSTS))

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        static = scope.get("path", "").startswith("/static/")

        async def send_wrapper(message: Any) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                headers += [(k, v) for k, v in self.fixed if k not in names]
                if not static and b"cache-control" not in names:
                    headers.append((b"cache-control", b"no-store"))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, send_wrapper)
