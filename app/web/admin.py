"""Administration pages (administrators only): accounts, API keys, the audit trail.

Every form post carries the session's CSRF token. A generated one-time password or a new
API key is shown once, on the page answering the post, and never stored in clear,
logged or put in a URL. Every action is audited by the services (acting user and the
id of the account or key, never a password or key).
"""

from __future__ import annotations

import math
from datetime import date
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Path, Query, Request
from fastapi.responses import RedirectResponse, Response

from app.api.deps import PageUser, SessionDep
from app.core.numbers import whole_number
from app.models import ROLES, User
from app.schemas.text import SafeText, text_problem
from app.services import audit
from app.services import users as users_service
from app.services.errors import Conflict, DomainError, Forbidden, InvalidInput
from app.web.render import attachment, check_csrf, render

__all__ = ["router"]

router = APIRouter(prefix="/admin", include_in_schema=False)

_FLASH_KEY = "admin_flash"
_AUDIT_PER_PAGE = 100
#: Record kinds the audit trail names (``AuditEvent.entity``).
_ENTITIES = ("patient", "analysis", "user", "api_key")


def _require_admin(user: PageUser) -> User:
    if not user.is_admin:
        raise Forbidden("only administrators may manage accounts, API keys and the audit "
                        "trail")
    return user


AdminUser = Annotated[User, Depends(_require_admin)]
Id = Annotated[int, Path(ge=1, le=2**31 - 1)]


async def _form(request: Request) -> dict[str, str]:
    form = await request.form()
    return {k: v for k, v in form.items() if isinstance(v, str)}


FormData = Annotated[dict[str, str], Depends(_form)]


def _safe_name(value: str, field: str) -> None:
    # Refused here, before the database: NUL in a PostgreSQL text column is a 500.
    problem = text_problem(value)
    if problem:
        raise InvalidInput(f"the {field} {problem}", field=field)


def _done(request: Request, url: str, message: str) -> RedirectResponse:
    """Redirect after a successful post, with a one-time status message."""
    request.session[_FLASH_KEY] = message
    return RedirectResponse(url, status_code=303)


def _flash(request: Request) -> str | None:
    msg = request.session.pop(_FLASH_KEY, None)
    return msg if isinstance(msg, str) else None


# --- accounts ------------------------------------------------------------------------

def _users_page(request: Request, session: Any, *, values: dict[str, str] | None = None,
                errors: dict[str, str] | None = None, status_code: int = 200) -> Response:
    return render(request, "admin_users.html", {
        "people": users_service.list_users(session, people_only=True), "roles": ROLES,
        "values": values or {"role": "clinician"}, "errors": errors or {},
        "flash": _flash(request), "locks": users_service.locked_users(session)},
        status_code)


def _one_time(request: Request, **ctx: Any) -> Response:
    return render(request, "admin_secret.html", ctx)


@router.get("/users")
def users_page(request: Request, user: AdminUser, session: SessionDep) -> Response:
    return _users_page(request, session)


@router.post("/users")
def user_create(request: Request, user: AdminUser, session: SessionDep,
                form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    values = {"username": form.get("username", "").strip()[:256],
              "role": form.get("role", "")[:16]}
    try:
        _safe_name(values["username"], "username")
        new, pw = users_service.create_user(session, username=values["username"],
                                            role=values["role"], actor=user, channel="web")
    except DomainError as exc:
        field = getattr(exc, "field", None) or "username"
        return _users_page(request, session, values=values, errors={field: exc.message},
                           status_code=exc.status_code)
    return _one_time(request, kind="password", title="Account created",
                     lead=f"The {new.role} account {new.username!r} was created.",
                     subject=new.username, secret=pw)


@router.post("/users/{user_id}/reset")
def user_reset(request: Request, user_id: Id, user: AdminUser, session: SessionDep,
               form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    target = users_service.get_person(session, user_id)
    if target.id == user.id:
        raise Conflict("change your own password on the Change password page")
    if not target.is_active:
        raise Conflict(f"{target.username!r} is deactivated; reactivate the account first")
    pw = users_service.reset_password(session, username=target.username, actor=user,
                                      channel="web")
    return _one_time(request, kind="password", title="Password reset",
                     lead=f"The password of {target.username!r} was reset; their sessions "
                          "have ended.", subject=target.username, secret=pw)


@router.post("/users/{user_id}/deactivate")
def user_deactivate(request: Request, user_id: Id, user: AdminUser, session: SessionDep,
                    form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    target = users_service.deactivate_user(session, user_id=user_id, actor=user)
    return _done(request, "/admin/users",
                 f"{target.username!r} was deactivated; their sessions have ended.")


@router.post("/users/{user_id}/unlock")
def user_unlock(request: Request, user_id: Id, user: AdminUser, session: SessionDep,
                form: FormData) -> Response:
    """Lift a lock-out after failed logins (audited as ``user.unlock``)."""
    check_csrf(request, form.get("csrf_token"))
    target = users_service.get_person(session, user_id)
    cleared = users_service.unlock_user(session, user_id=user_id, actor=user)
    return _done(request, "/admin/users", f"{target.username!r} was unlocked." if cleared
                 else f"{target.username!r} was not locked.")


@router.post("/users/{user_id}/reactivate")
def user_reactivate(request: Request, user_id: Id, user: AdminUser, session: SessionDep,
                    form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    target = users_service.reactivate_user(session, user_id=user_id, actor=user)
    return _done(request, "/admin/users", f"{target.username!r} was reactivated.")


# --- API keys ------------------------------------------------------------------------

def _keys_page(request: Request, session: Any, *, values: dict[str, str] | None = None,
               errors: dict[str, str] | None = None, status_code: int = 200) -> Response:
    return render(request, "admin_api_keys.html", {
        "keys": users_service.list_api_keys(session), "roles": ROLES,
        "values": values or {"role": "clinician"}, "errors": errors or {},
        "flash": _flash(request), "locks": users_service.locked_users(session)},
        status_code)


@router.get("/api-keys")
def api_keys_page(request: Request, user: AdminUser, session: SessionDep) -> Response:
    return _keys_page(request, session)


@router.post("/api-keys")
def api_key_create(request: Request, user: AdminUser, session: SessionDep,
                   form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    values = {"name": form.get("name", "").strip()[:256], "role": form.get("role", "")[:16]}
    try:
        _safe_name(values["name"], "name")
        k = users_service.create_api_key(session, name=values["name"], role=values["role"],
                                         actor=user, channel="web")
    except DomainError as exc:
        field = getattr(exc, "field", None) or "name"
        field = "name" if field == "username" else field
        return _keys_page(request, session, values=values, errors={field: exc.message},
                          status_code=exc.status_code)
    return _one_time(request, kind="key", title="API key created",
                     lead=f"The API key {k.name!r} ({k.role}) was created.",
                     subject=k.name, secret=k.key)


@router.post("/api-keys/{key_id}/revoke")
def api_key_revoke(request: Request, key_id: Id, user: AdminUser, session: SessionDep,
                   form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    row = users_service.get_api_key(session, key_id)
    users_service.revoke_api_key(session, name=row.name, actor=user, channel="web")
    return _done(request, "/admin/api-keys", f"The API key {row.name!r} was revoked.")


# --- audit trail ---------------------------------------------------------------------

_Text = Annotated[SafeText, Query(max_length=64)]


def _audit_filter(values: dict[str, str]) -> tuple[audit.AuditFilter, dict[str, str]]:
    """The filter of the audit form's values, and a message per invalid field."""
    errors: dict[str, str] = {}
    days: dict[str, date | None] = {}
    for key in ("from", "to"):
        raw = values[key]
        days[key] = None
        if raw:
            try:
                days[key] = date.fromisoformat(raw)
            except ValueError:
                errors[key] = "a date YYYY-MM-DD"
    entity_id: int | None = None
    if values["record"]:
        entity_id = whole_number(values["record"], low=1, high=2**31)
        if entity_id is None:
            errors["record"] = "a record id is a positive whole number"
    if values["entity"] and values["entity"] not in _ENTITIES:
        errors["entity"] = f"one of {', '.join(_ENTITIES)}"
    since, until = days["from"], days["to"]
    if since and until and since > until:
        errors["to"] = "the last day comes before the first"
    return audit.AuditFilter(actor=values["user"] or None, action=values["action"] or None,
                             entity=values["entity"] or None, entity_id=entity_id,
                             since=since, until=until), errors


def _audit_values(user_name: str, action: str, entity: str, record: str, since: str,
                  until: str) -> dict[str, str]:
    return {"user": user_name.strip(), "action": action.strip(), "entity": entity.strip(),
            "record": record.strip(), "from": since.strip(), "to": until.strip()}


@router.get("/audit")
def audit_page(request: Request, user: AdminUser, session: SessionDep,
               user_name: Annotated[SafeText, Query(alias="user", max_length=64)] = "",
               action: _Text = "", entity: _Text = "", record: _Text = "",
               since: Annotated[str, Query(alias="from", max_length=32)] = "",
               until: Annotated[str, Query(alias="to", max_length=32)] = "",
               page: Annotated[int, Query(ge=1, le=100000)] = 1) -> Response:
    values = _audit_values(user_name, action, entity, record, since, until)
    filt, errors = _audit_filter(values)
    if errors:
        return render(request, "admin_audit.html", {
            "events": [], "total": 0, "page": 1, "pages": 1, "values": values,
            "errors": errors, "entities": _ENTITIES, "query_for": None,
            "csv_url": None}, 422)
    events, total = audit.search(session, filt, limit=_AUDIT_PER_PAGE,
                                 offset=(page - 1) * _AUDIT_PER_PAGE)
    given = {k: v for k, v in values.items() if v}
    return render(request, "admin_audit.html", {
        "events": events, "total": total, "page": page, "values": values, "errors": {},
        "pages": max(1, math.ceil(total / _AUDIT_PER_PAGE)), "entities": _ENTITIES,
        "query_for": lambda n: "?" + urlencode({**given, "page": n}),
        "csv_url": "/admin/audit.csv" + ("?" + urlencode(given) if given else ""),
        "export_max": audit.EXPORT_MAX_ROWS})


@router.get("/audit.csv")
def audit_export(request: Request, user: AdminUser, session: SessionDep,
                 user_name: Annotated[SafeText, Query(alias="user", max_length=64)] = "",
                 action: _Text = "", entity: _Text = "", record: _Text = "",
                 since: Annotated[str, Query(alias="from", max_length=32)] = "",
                 until: Annotated[str, Query(alias="to", max_length=32)] = "") -> Response:
    """Every event matching the filter (up to ``EXPORT_MAX_ROWS``) as CSV."""
    filt, errors = _audit_filter(_audit_values(user_name, action, entity, record, since,
                                               until))
    if errors:
        raise InvalidInput("; ".join(f"{k}: {v}" for k, v in errors.items()))
    events, _ = audit.search(session, filt, limit=audit.EXPORT_MAX_ROWS)
    body = audit.export_csv(events)
    # Recorded after the query, so an export never lists itself.
    audit.record(session, user=user, action="audit.export", channel="web")
    session.commit()
    return attachment(body.encode(), "text/csv; charset=utf-8", "hipstress-audit.csv")
