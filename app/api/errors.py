"""Domain errors → HTTP responses, in one place for the API and the pages."""

from __future__ import annotations

import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from app.api.deps import LoginRequired, NotAuthenticated, PasswordChangeRequired
from app.api.schemas import (
    ErrorResponse,
    ModelDomainErrorResponse,
    ValidationErrorResponse,
)
from app.services.errors import DomainError
from hipmodel.validation import ModelDomainError

__all__ = ["install_exception_handlers", "responses", "clean_errors"]

_DESCRIPTIONS: dict[int, tuple[str, Any]] = {
    401: ("Missing or invalid API key / session", ErrorResponse),
    403: ("Your role does not allow this", ErrorResponse),
    404: ("Not found, or not visible to you", ErrorResponse),
    409: ("Conflicts with an existing record", ErrorResponse),
    412: ("The record changed since you read it (stale If-Match): read it again",
          ErrorResponse),
    413: ("The uploaded file is too large (the limit is in the message)", ErrorResponse),
    422: ("Invalid input (field, unit and allowed range), or the hip lies outside the "
          "model's validity (reason and message)", ValidationErrorResponse),
}


def responses(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries for the given status codes."""
    out: dict[int | str, dict[str, Any]] = {}
    for c in codes:
        desc, model = _DESCRIPTIONS[c]
        out[c] = {"description": desc, "model": model}
    if 422 in codes:
        # Either shape, and nothing beside the anyOf: a sibling "$ref" (what "model" adds)
        # would make validators read the 422 as the validation shape only. Both models
        # are put into the components by app.api.routes.docs.
        del out[422]["model"]
        out[422]["content"] = {"application/json": {"schema": {"anyOf": [
            {"$ref": "#/components/schemas/ValidationErrorResponse"},
            {"$ref": "#/components/schemas/ModelDomainErrorResponse"},
            # an input no range check can express (e.g. previous_id of another patient)
            {"$ref": "#/components/schemas/ErrorResponse"},
        ]}}}
    return out


def _text(x: Any) -> str:
    # Lone surrogates (valid in JSON, not in UTF-8) would make the error body unsendable.
    return str(x).encode("utf-8", "backslashreplace").decode("utf-8")


def _safe_input(inp: Any) -> tuple[bool, Any]:
    """Whether the offending input may be echoed, and how: only finite numbers, booleans,
    null and short strings that encode as UTF-8 (no lone surrogates), so that an error
    body can always be serialised and never repeats a long or hostile value."""
    if inp is None or isinstance(inp, bool):
        return True, inp
    if isinstance(inp, int):  # not a number of 400 digits
        return abs(inp) < 2**63, inp
    if isinstance(inp, float):
        return math.isfinite(inp), inp
    if isinstance(inp, str) and len(inp) <= 200:
        try:
            inp.encode("utf-8")
        except UnicodeEncodeError:
            return False, None
        return "\x00" not in inp, inp
    return False, None


def _allowed_methods(request: Request) -> str | None:
    """The ``Allow`` header of a 405: every method some route accepts on this path (each
    method has its own route, so the one that raised knows only its own)."""
    from starlette.routing import Match

    allowed = []
    for method in ("DELETE", "GET", "HEAD", "OPTIONS", "PATCH", "POST", "PUT"):
        scope = {**request.scope, "method": method}
        if any(route.matches(scope)[0] == Match.FULL for route in request.app.router.routes):
            allowed.append(method)
    return ", ".join(allowed) or None


def clean_errors(raw: Any) -> list[dict[str, Any]]:
    """Validation errors in the documented shape, safe to serialise: messages and
    locations without lone surrogates, the input only when :func:`_safe_input` allows."""
    errors = []
    for e in raw:
        msg = _text(e.get("msg", ""))
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        item: dict[str, Any] = {"loc": [_text(x) if not isinstance(x, int) else x
                                        for x in e.get("loc", ())],
                                "msg": msg, "type": _text(e.get("type", ""))}
        ok, inp = _safe_input(e.get("input"))
        if ok:
            item["input"] = inp
        errors.append(item)
    return errors


def _is_api(request: Request) -> bool:
    return request.url.path.startswith("/api/")


def install_exception_handlers(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    @app.exception_handler(NotAuthenticated)
    async def _unauth(request: Request, exc: NotAuthenticated) -> Response:
        return JSONResponse({"detail": "Not authenticated: send X-API-Key or a Bearer key"},
                            status_code=401, headers={"WWW-Authenticate": "Bearer"})

    @app.exception_handler(LoginRequired)
    async def _login(request: Request, exc: LoginRequired) -> Response:
        from urllib.parse import quote

        return RedirectResponse(f"/login?next={quote(exc.next_url, safe='/')}",
                                status_code=303)

    @app.exception_handler(PasswordChangeRequired)
    async def _password(request: Request, exc: PasswordChangeRequired) -> Response:
        return RedirectResponse("/account/password", status_code=303)

    @app.exception_handler(ModelDomainError)
    async def _domain_model(request: Request, exc: ModelDomainError) -> Response:
        body = ModelDomainErrorResponse.model_validate(
            {"detail": {"reason": exc.reason, "message": str(exc)}})
        return JSONResponse(body.model_dump(), status_code=422)

    @app.exception_handler(DomainError)
    async def _domain(request: Request, exc: DomainError) -> Response:
        if not _is_api(request):
            from app.web.render import error_page

            return error_page(request, exc.status_code, exc.message)
        return JSONResponse({"detail": exc.message}, status_code=exc.status_code)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError) -> Response:
        errors = clean_errors(exc.errors())
        if not _is_api(request):
            from app.web.render import error_page

            return error_page(request, 422, "; ".join(str(e["msg"]) for e in errors))
        return JSONResponse({"detail": errors}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException) -> Response:
        headers = dict(getattr(exc, "headers", None) or {})
        if exc.status_code == 405:
            allow = _allowed_methods(request)
            if allow:
                headers["Allow"] = allow
        if not _is_api(request) and exc.status_code in (404, 405):
            from app.web.render import error_page

            page = error_page(request, exc.status_code, str(exc.detail))
            page.headers.update(headers)
            return page
        if exc.status_code == 400:
            # FastAPI's "error parsing the body" (bytes that are not JSON/UTF-8): bad
            # input like any other, so the API answers 422 in the documented shape.
            return JSONResponse({"detail": [{"loc": ["body"], "msg": str(exc.detail),
                                             "type": "body_parsing"}]}, status_code=422)
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code,
                            headers=headers or None)
