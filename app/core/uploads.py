"""Reading a request body with a size limit, before anything parses it."""

from __future__ import annotations

from starlette.requests import Request

__all__ = ["read_limited", "declared_length"]


def declared_length(request: Request) -> int | None:
    """The ``Content-Length`` the client announced, if it is a number."""
    value = request.headers.get("content-length", "")
    return int(value) if value.isdigit() else None


async def read_limited(request: Request, limit: int) -> bytes | None:
    """The body of ``request``, or ``None`` as soon as it exceeds ``limit`` bytes (an
    announced length above the limit is refused without reading anything)."""
    length = declared_length(request)
    if length is not None and length > limit:
        return None
    buf = bytearray()
    async for chunk in request.stream():
        buf += chunk
        if len(buf) > limit:
            return None
    return bytes(buf)
