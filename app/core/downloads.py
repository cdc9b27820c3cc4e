"""File downloads, for the pages and the API alike."""

from __future__ import annotations

from fastapi.responses import Response

__all__ = ["attachment"]


def attachment(body: bytes, media_type: str, filename: str) -> Response:
    """A file download (``Content-Disposition: attachment``)."""
    return Response(body, media_type=media_type,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})
