"""The FastAPI application: pages, REST API ``/api/v1``, health probes, static files.

``create_app()`` builds an application from :class:`~app.core.config.Settings`; the
module-level ``app`` (``uvicorn app.main:app``) uses the environment. The database schema
is migrated at start-up (lifespan) and, for ASGI test clients that skip the lifespan, on
first use.
"""

from __future__ import annotations

import gc
import logging
import threading
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles
from starlette.concurrency import run_in_threadpool
from starlette.middleware.sessions import SessionMiddleware

from app.api.errors import install_exception_handlers
from app.api.routes import analyses, archive, compute, cup, docs, fhir, health, patients
from app.core import limits
from app.core.clock import zone_of
from app.core.config import Settings, get_settings
from app.core.db import Database
from app.core.headers import SecurityHeadersMiddleware
from app.core.idempotency import IdempotencyMiddleware
from app.core.logging import RequestLogMiddleware
from app.services import figure_cache, key_cache, pdf_pool, reports
from app.web.activity import router as activity_router
from app.web.admin import router as admin_router
from app.web.archive import router as archive_pages_router
from app.web.batch import router as batch_router
from app.web.compare import router as compare_router
from app.web.cup import router as cup_router
from app.web.help import router as help_router
from app.web.nomograms import router as nomograms_router
from app.web.pages import router as pages_router
from app.web.patient_edit import router as patient_edit_router
from app.web.render import make_templates
from app.web.research import router as research_router
from app.web.site import router as site_router
from app.web.validation import router as validation_router

__all__ = ["create_app", "app"]

_log = logging.getLogger("hipstress.app")

TAGS = [
    {"name": "compute", "description": "Force and contact stress, nothing stored."},
    {"name": "patients", "description": "Patient records and their analyses."},
    {"name": "analyses", "description": "Stored, immutable analyses and their reports."},
    {"name": "archive", "description": "Saved analyses and whole patients: export and "
                                       "import (recomputed by the current model)."},
    {"name": "fhir", "description": "HL7 FHIR R4B export and import (docs/integration.md)."},
    {"name": "health", "description": "Liveness and readiness probes."},
]


def _viewer_hooks(app: FastAPI) -> list[Any]:
    """Lifespan hooks of the 3D viewer (``app.viewer.lifespan_hooks(app)``), if any."""
    try:
        import app.viewer as viewer
    except ModuleNotFoundError as exc:
        if exc.name != "app.viewer":
            raise
        return []
    hooks = getattr(viewer, "lifespan_hooks", None)
    return list(hooks(app)) if callable(hooks) else []


def _freeze_heap() -> None:
    """Move every object alive now out of the garbage collector's sight.

    Start-up objects (modules, mappers, the app) live as long as the process; a full
    collection walking them paused every request in flight (bench/bench_api.py,
    PostgreSQL: up to 157 ms of CPU per full collection before, 2.3 ms with the heap
    frozen after the migrations and again after the report warm-up).
    """
    gc.collect()
    gc.freeze()


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the application (no database connection is opened until start-up)."""
    settings = settings or get_settings()
    db = Database(settings.database_url)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        await run_in_threadpool(db.migrate)
        db.start_checkpointer()
        _freeze_heap()
        # pictures of stored analyses, drawn once and kept across restarts
        figure_cache.configure(settings.data_dir)
        # (the warm-up freezes the heap again when it is done: reports.warm_up)
        pdf_pool.start(settings.pdf_workers, log_level=settings.log_level,
                       log_json=settings.log_json)
        warmed: threading.Event = app.state.warmed_up

        def warm() -> None:
            try:
                reports.warm_up(settings.static_dir.parent, env=app.state.templates.env)
            finally:
                warmed.set()  # reported by /readyz (a load balancer may wait for it)

        threading.Thread(target=warm, name="report-warm-up", daemon=True).start()
        _log.info("started", extra={"database": db.engine.dialect.name})
        hooks = _viewer_hooks(app)
        # Each hook is an async context manager factory (start on enter, stop on exit).
        entered = []
        try:
            for hook in hooks:
                cm = hook()
                await cm.__aenter__()
                entered.append(cm)
            yield
        finally:
            for cm in reversed(entered):
                await cm.__aexit__(None, None, None)
            pdf_pool.stop()
            db.dispose()
            _log.info("stopped")

    app = FastAPI(
        title="HIPSTRESS",
        version="0.1.0",
        summary="Hip joint force and contact stress from an AP radiograph",
        description=(
            "REST API for hospital systems. Authenticate with an API key created by an "
            "administrator (`hipstress api-keys create --name NAME`), sent as `X-API-Key` "
            "or `Authorization: Bearer`. Inputs are in the clinician's units (mm, degrees, "
            "kg); results use the keys of `hipstress analyse --json`."
        ),
        openapi_tags=TAGS,
        lifespan=lifespan,
        docs_url=None,  # served from the product's own files by app/api/routes/docs.py
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.db = db
    app.state.api_keys = key_cache.ApiKeyCache(settings.api_key_cache_s)
    key_cache.install(app.state.api_keys, db.session_factory)
    app.state.templates = make_templates(
        str(settings.templates_dir), zone=zone_of(settings.timezone),
        institution=settings.institution, department=settings.department)
    app.state.warmed_up = threading.Event()  # set when the report warm-up has finished

    # Innermost: it reads the session cookie; replays still get the headers and the log.
    app.add_middleware(IdempotencyMiddleware)
    app.add_middleware(
        SessionMiddleware,
        secret_key=settings.resolved_secret_key(),
        session_cookie="hipstress_session",
        max_age=settings.session_max_age_s,
        same_site="lax",
        https_only=settings.secure_cookies,
    )
    app.add_middleware(SecurityHeadersMiddleware, hsts=settings.send_hsts)
    app.add_middleware(RequestLogMiddleware)
    limits.install(app)  # body limits outermost; 500s keep the connection alive
    install_exception_handlers(app)

    app.include_router(health.router)
    app.include_router(compute.router)
    app.include_router(cup.router)
    app.include_router(patients.router)
    app.include_router(analyses.router)
    app.include_router(archive.router)
    app.include_router(fhir.router)
    app.include_router(fhir.public_router)
    # --- 3D viewer (app/api/routes/viewer.py, owned by the viewer work) ---------------
    try:
        from app.api.routes.viewer import router as viewer_router
    except ModuleNotFoundError as exc:
        if exc.name != "app.api.routes.viewer":
            raise
    else:
        from app.api.routes.viewer_activity import router as viewer_activity_router

        app.include_router(viewer_router)
        app.include_router(viewer_activity_router)
    # ----------------------------------------------------------------------------------
    app.include_router(admin_router)
    app.include_router(compare_router)  # before /analyses/{analysis_id}
    app.include_router(pages_router)
    app.include_router(patient_edit_router)
    app.include_router(research_router)
    app.include_router(archive_pages_router)
    app.include_router(help_router)
    app.include_router(site_router)
    docs.install(app)
    app.include_router(validation_router)
    app.include_router(batch_router)
    app.include_router(nomograms_router)
    app.include_router(activity_router)
    app.include_router(cup_router)
    app.mount("/static", StaticFiles(directory=str(settings.static_dir)), name="static")
    return app


app = create_app()
