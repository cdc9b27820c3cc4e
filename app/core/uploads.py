"""Reading a request body with a size limit, before anything parses it."""

from __future__ import annotations

from starlette.datastructures import UploadFile
from starlette.requests import Request

from app.core.numbers import whole_number

__all__ = ["read_limited", "declared_length", "read_text_upload"]


def declared_length(request: Request) -> int | None:
    """The ``Content-Length`` the client announced, if it is a number."""
    value = request.headers.get("content-length", "")
    return whole_number(value)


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


async def read_text_upload(upload: UploadFile, limit: int) -> tuple[str | None, str | None]:
    """The text of an uploaded file (UTF-8, a BOM dropped) and ``None``, or ``None`` and
    the message for the form: larger than ``limit`` bytes, or not UTF-8."""
    data = await upload.read(limit + 1)
    if len(data) > limit:
        return None, f"the file is larger than {limit / 2**20:g} MiB"
    try:
        return data.decode("utf-8-sig"), None
    except UnicodeDecodeError:
        return None, "the file is not UTF-8 text"
