"""Files browsers ask for at fixed addresses: ``/favicon.ico``."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, Response

__all__ = ["router"]

router = APIRouter(include_in_schema=False)


@router.get("/favicon.ico")
def favicon(request: Request) -> Response:
    # Browsers and bookmark tools fetch this path without reading the page's <link>.
    path = request.app.state.settings.static_dir / "favicon.ico"
    return FileResponse(path, media_type="image/x-icon",
                        headers={"Cache-Control": "public, max-age=86400"})
