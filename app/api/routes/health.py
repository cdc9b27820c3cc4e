"""Liveness ``/healthz`` and readiness ``/readyz`` probes (no authentication)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

__all__ = ["router"]

router = APIRouter(tags=["health"])


@router.get("/healthz", summary="The process is alive")
async def healthz() -> dict[str, str]:
    """Always ``{"status": "ok"}`` while the process serves requests (answered on the
    event loop: it needs no worker thread)."""
    return {"status": "ok"}


@router.get("/readyz", summary="The database is reachable and migrated",
            responses={503: {"description": "not ready"}})
def readyz(request: Request) -> Any:
    """200 when the database answers and the schema is at the newest migration.

    ``warmed_up`` says whether the start-up warm-up (fonts, plotting and PDF code, one
    report printed, then the heap frozen: a few seconds of one core) has finished. The
    process serves requests before that, only the first report is slower and the
    warm-up competes for the CPU, so it does not make the process unready."""
    db = request.app.state.db
    ok = db.ping() and db._migrated
    warmed = getattr(request.app.state, "warmed_up", None)
    return JSONResponse({"status": "ready" if ok else "not ready", "database": ok,
                         "warmed_up": bool(warmed is not None and warmed.is_set())},
                        status_code=200 if ok else 503)
