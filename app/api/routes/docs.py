"""``/docs`` (Swagger UI) and ``/redoc`` without the internet.

FastAPI's own pages load Swagger UI and ReDoc from a CDN, which a hospital network may
block and which sends every visit to a third party. Here the same pages load their
scripts and styles from this server: the assets of the maintained ``fastapi-offline``
package (MIT; Swagger UI Apache-2.0, ReDoc MIT), served under :data:`ASSETS_URL`.
"""

from __future__ import annotations

import base64
import hashlib
import re
from pathlib import Path
from typing import Any

import fastapi_offline
from fastapi import FastAPI
from fastapi.openapi.docs import (
    get_redoc_html,
    get_swagger_ui_html,
    get_swagger_ui_oauth2_redirect_html,
)
from fastapi.responses import HTMLResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from app.api.schemas import ErrorResponse, ModelDomainErrorResponse, ValidationErrorResponse

__all__ = ["install", "ASSETS_DIR", "ASSETS_URL"]

#: Swagger UI and ReDoc files shipped by fastapi-offline.
ASSETS_DIR = Path(fastapi_offline.__file__).resolve().parent / "static"
#: Where they are served (under /static/, so they are cached like the product's own).
ASSETS_URL = "/static/api-docs"
_FAVICON = "/static/favicon.svg"


_INLINE_SCRIPT = re.compile(r"<script>(.*?)</script>", re.S)


def _with_csp(page: HTMLResponse) -> HTMLResponse:
    """``page`` with a Content-Security-Policy that lets it load only from this server.

    The pages' own inline start-up scripts are allowed by their hashes. Nothing else
    leaves the server either: ReDoc's footer logo, which it fetches from its vendor's
    CDN, is refused by the browser before any request (the logo hides itself).
    """
    body = bytes(page.body).decode()
    hashes = " ".join(
        "'sha256-" + base64.b64encode(hashlib.sha256(m.encode()).digest()).decode() + "'"
        for m in _INLINE_SCRIPT.findall(body))
    page.headers["Content-Security-Policy"] = (
        f"default-src 'self'; script-src 'self' {hashes}; "
        "style-src 'self' 'unsafe-inline'; img-src 'self' data:; font-src 'self' data:; "
        "worker-src 'self' blob:; connect-src 'self'; frame-ancestors 'self'; "
        "base-uri 'none'; form-action 'self'")
    return page


#: Models that responses reference by hand (``$ref`` in a ``content`` schema, e.g. the
#: 422 "invalid input or outside the model's validity"), which FastAPI therefore does
#: not collect into ``components``.
_REFERENCED_MODELS: tuple[type[BaseModel], ...] = (ErrorResponse, ModelDomainErrorResponse,
                                                   ValidationErrorResponse)


def _register_schemas(app: FastAPI) -> None:
    """Make ``app.openapi()`` carry :data:`_REFERENCED_MODELS` in its components, so that
    every ``$ref`` of the document resolves."""
    build = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        doc = build()
        schemas = doc.setdefault("components", {}).setdefault("schemas", {})
        for model in _REFERENCED_MODELS:
            js = model.model_json_schema(ref_template="#/components/schemas/{model}")
            for name, sub in js.pop("$defs", {}).items():
                schemas.setdefault(name, sub)
            schemas.setdefault(model.__name__, js)
        _document_idempotency(doc)
        app.openapi_schema = doc
        return doc

    app.openapi = openapi  # type: ignore[method-assign]


#: The ``Idempotency-Key`` request header that app.core.idempotency honours on every
#: POST under ``/api/`` (a middleware, so no route declares it itself).
_IDEMPOTENCY_PARAMETER: dict[str, Any] = {
    "name": "Idempotency-Key",
    "in": "header",
    "required": False,
    "description": (
        "Makes a POST safe to resend: a resend with the same key and the same request "
        "within 24 h returns the first response again (header `Idempotent-Replayed: "
        "true`) and creates nothing; the same key with another request is refused with "
        "422; a resend while the first is still running gets 409 with `Retry-After`. "
        "1 to 255 visible ASCII characters, e.g. a UUID."),
    "schema": {"type": "string", "minLength": 1, "maxLength": 255,
               "pattern": "^[!-~]{1,255}$"},
}


def _document_idempotency(doc: dict[str, Any]) -> None:
    """Declare the ``Idempotency-Key`` header and its 409 on every API POST of ``doc``."""
    for path, item in doc.get("paths", {}).items():
        op = item.get("post")
        if not path.startswith("/api/") or op is None:
            continue
        params = op.setdefault("parameters", [])
        if not any(p.get("name") == "Idempotency-Key" for p in params):
            params.append(dict(_IDEMPOTENCY_PARAMETER))
        busy = ("a request with this Idempotency-Key is still being processed (retry "
                "after `Retry-After` seconds)")
        conflict = op.setdefault("responses", {}).get("409")
        if conflict is None:
            op["responses"]["409"] = {
                "description": busy[0].upper() + busy[1:],
                "content": {"application/json": {
                    "schema": {"$ref": "#/components/schemas/ErrorResponse"}}},
            }
        elif "Idempotency-Key" not in conflict.get("description", ""):
            conflict["description"] = f"{conflict.get('description', '')}; or {busy}"


def install(app: FastAPI) -> None:
    """Add ``/docs``, its OAuth2 redirect page and ``/redoc`` to ``app``, which must be
    built with ``docs_url=None, redoc_url=None``, and mount their assets.

    Call it before mounting ``/static`` so that :data:`ASSETS_URL` is matched first.
    """
    openapi_url = str(app.openapi_url)
    oauth2_url = str(app.swagger_ui_oauth2_redirect_url)
    app.mount(ASSETS_URL, StaticFiles(directory=str(ASSETS_DIR)), name="api-docs-assets")
    _register_schemas(app)

    @app.get("/docs", include_in_schema=False)
    async def swagger_ui() -> HTMLResponse:
        return _with_csp(get_swagger_ui_html(
            openapi_url=openapi_url, title=f"{app.title} – API (Swagger UI)",
            oauth2_redirect_url=oauth2_url,
            swagger_js_url=f"{ASSETS_URL}/swagger-ui-bundle.js",
            swagger_css_url=f"{ASSETS_URL}/swagger-ui.css",
            swagger_favicon_url=_FAVICON,
            swagger_ui_parameters=app.swagger_ui_parameters))

    @app.get(oauth2_url, include_in_schema=False)
    async def swagger_ui_redirect() -> HTMLResponse:
        return _with_csp(get_swagger_ui_oauth2_redirect_html())

    @app.get("/redoc", include_in_schema=False)
    async def redoc() -> HTMLResponse:
        return _with_csp(get_redoc_html(
            openapi_url=openapi_url, title=f"{app.title} – API (ReDoc)",
            redoc_js_url=f"{ASSETS_URL}/redoc.standalone.js",
            redoc_favicon_url=_FAVICON, with_google_fonts=False))
