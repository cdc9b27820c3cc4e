"""HTML pages: login, patients, the new-analysis form, results, report, exports
(the administration pages are in :mod:`app.web.admin`).

Routes are thin: they parse the form, call the services and render a template. Every
form post carries the session's CSRF token. Invalid input re-renders the form with a
message beside each field (status 422), never an error page.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Path, Query, Request
from fastapi.responses import RedirectResponse, Response
from pydantic import ValidationError

from app.api.deps import (
    SESSION_EPOCH_KEY,
    SESSION_USER_KEY,
    OptionalPageUser,
    PageUser,
    SessionDep,
)
from app.core.db import get_database
from app.core.numbers import whole_number
from app.models import Analysis, Patient
from app.schemas.inputs import HipInputs
from app.schemas.text import SafeText
from app.services import analyses as analyses_service
from app.services import archive, audit, reports
from app.services import hips as hips_service
from app.services import patients as patients_service
from app.services.errors import Conflict, DomainError, Forbidden, InvalidInput
from app.services.patients import PatientData
from app.services.throttle import HashingBusy, Locked
from app.services.users import authenticate, change_password
from app.web.render import attachment, check_csrf, render
from hipmodel.validation import PARAMETERS, ModelDomainError

__all__ = ["router", "HIP_FIELDS", "OPTIONAL_FIELDS", "parse_analysis_form", "form_fields",
           "parse_number"]

router = APIRouter(include_in_schema=False)

#: Required radiograph parameters, in the order of the old program's form.
HIP_FIELDS = [
    ("c_mm", "C", "Pelvic width"),
    ("h_mm", "H", "Pelvic height"),
    ("z_mm", "z", "Greater trochanter, horizontal"),
    ("x_mm", "x", "Greater trochanter, vertical"),
    ("l_mm", "l", "Interhip distance"),
    ("r_mm", "r", "Femoral head radius"),
    ("ce_deg", "ϑ_CE", "Centre-edge angle"),
]
#: Optional fields: body mass and the necrotic cap.
OPTIONAL_FIELDS = [
    ("weight_kg", "m", "Body mass"),
    ("necrosis_theta_deg", "ϑ_N", "Necrosis centre, polar angle"),
    ("necrosis_phi_deg", "φ_N", "Necrosis centre, azimuth (0 medial, 180 lateral)"),
    ("necrosis_size_deg", "ϑ_0", "Necrosis angular radius"),
]
_REQUIRED = {n for n, _, _ in HIP_FIELDS}
_NECROSIS = ("necrosis_theta_deg", "necrosis_phi_deg", "necrosis_size_deg")
_PATIENT_FIELDS = ("identifier", "name", "sex", "birth_date", "side")


async def _form(request: Request) -> dict[str, str]:
    form = await request.form()
    return {k: v for k, v in form.items() if isinstance(v, str)}


FormData = Annotated[dict[str, str], Depends(_form)]
Id = Annotated[int, Path(ge=1, le=2**31 - 1)]


def _safe_next(url: str | None) -> str:
    if url and url.startswith("/") and not url.startswith("//") and "\\" not in url:
        return url
    return "/"


def _redirect(url: str) -> RedirectResponse:
    return RedirectResponse(url, status_code=303)


def _field_info(name: str) -> dict[str, Any]:
    p = PARAMETERS[name]
    unit = "°" if p.unit == "deg" else p.unit
    return {"name": name, "unit": unit, "min": p.minimum, "max": p.maximum,
            "hint": f"{p.minimum:g} to {p.maximum:g} {unit}"}


def form_fields(specs: list[tuple[str, str, str]]) -> list[dict[str, Any]]:
    """Template data of numeric fields ``(name, symbol, label)``: unit, range and hint."""
    return [{**_field_info(n), "symbol": s, "label": lab} for n, s, lab in specs]


def parse_number(name: str, label: str, text: str) -> tuple[float | None, str | None]:
    """A non-empty form value → ``(value, None)``, or ``(None, message)`` naming the
    field, its unit and allowed range. Accepts a decimal comma (``60,9``)."""
    info = _field_info(name)
    try:
        value = float(text.replace(",", "."))
    except ValueError:
        return None, f"{label} must be a number in {info['unit']} ({info['hint']})"
    if not math.isfinite(value):
        return None, f"{label} must be a finite number ({info['hint']})"
    p = PARAMETERS[name]
    if not p.minimum <= value <= p.maximum:
        return None, p.message(value)
    return value, None


# --- login ---------------------------------------------------------------------------

@router.get("/login")
def login_page(request: Request, user: OptionalPageUser,
               next: Annotated[str | None, Query(max_length=2000)] = None) -> Response:
    if user is not None:
        return _redirect(_safe_next(next))
    return render(request, "login.html", {"next": _safe_next(next), "error": None})


@router.post("/login")
def login(request: Request, session: SessionDep, form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    nxt = _safe_next(form.get("next"))
    username = form.get("username", "")[:64]
    settings = request.app.state.settings
    try:
        user = authenticate(session, username, form.get("password", "")[:1000],
                            address=request.client.host if request.client else None,
                            policy=settings.login_policy(),
                            hash_timeout=settings.login_hash_queue_timeout_s)
    except (Locked, HashingBusy) as exc:
        page = render(request, "login.html", {"next": nxt, "username": username,
                                              "error": exc.message}, exc.status_code)
        page.headers["Retry-After"] = str(exc.retry_after)
        return page
    if user is None:
        return render(request, "login.html", {"next": nxt, "username": username,
                                              "error": "Unknown user or wrong password."},
                      401)
    request.session.clear()  # a fresh session (and CSRF token) after login
    request.session[SESSION_USER_KEY] = user.id
    request.session[SESSION_EPOCH_KEY] = user.session_epoch
    return _redirect(nxt)


@router.post("/logout")
def logout(request: Request, user: PageUser, session: SessionDep, form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    audit.record(session, user=user, action="user.logout", entity="user", entity_id=user.id)
    user.session_epoch += 1  # copies of this cookie stop working too
    session.commit()
    request.session.clear()
    return _redirect("/login")


@router.get("/account/password")
def password_page(request: Request, user: PageUser) -> Response:
    return render(request, "account_password.html", {"errors": {}, "done": False})


@router.post("/account/password")
def password_change(request: Request, user: PageUser, session: SessionDep,
                    form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    new = form.get("new_password", "")[:1000]
    if new != form.get("new_password_again", "")[:1000]:
        return render(request, "account_password.html",
                      {"errors": {"new_password_again": "the two new passwords differ"},
                       "done": False}, 422)
    try:
        change_password(session, user, current=form.get("current_password", "")[:1000],
                        new=new)
    except InvalidInput as exc:
        return render(request, "account_password.html",
                      {"errors": {exc.field or "new_password": exc.message}, "done": False},
                      422)
    # change_password ended the user's other sessions; this one continues.
    request.session[SESSION_EPOCH_KEY] = user.session_epoch
    return render(request, "account_password.html", {"errors": {}, "done": True})


@router.get("/")
def home(user: PageUser) -> Response:
    return _redirect("/patients" if user.may_see_patients else "/analyses")


# --- patients ------------------------------------------------------------------------

@router.get("/patients")
def patient_list(
    request: Request, user: PageUser, session: SessionDep,
    q: Annotated[SafeText | None, Query(max_length=200)] = None,
    page: Annotated[int, Query(ge=1, le=100000)] = 1,
    deleted: Annotated[bool, Query()] = False,
) -> Response:
    if not user.may_see_patients:
        raise Forbidden("your role does not give access to patient records")
    per_page = 25
    items, total = patients_service.search_patients(
        session, user, query=q, limit=per_page, offset=(page - 1) * per_page,
        include_deleted=deleted)
    audit.record_list(session, user=user, action="patient.list", count=len(items))
    pages = max(1, math.ceil(total / per_page))
    return render(request, "patients.html", {
        "patients": items, "total": total, "q": q or "", "page": page, "pages": pages,
        "deleted": deleted and user.is_admin,
        "query_for": lambda p: "?" + urlencode(
            {k: v for k, v in {"q": q or "", "page": p,
                               "deleted": "true" if deleted else ""}.items() if v}),
    })


def _patient_form_values(form: dict[str, str]) -> dict[str, str]:
    return {k: form.get(k, "").strip() for k in (*_PATIENT_FIELDS, "notes")}


def _patient_errors(exc: ValidationError) -> dict[str, str]:
    out: dict[str, str] = {}
    for e in exc.errors():
        field = str(e["loc"][0]) if e["loc"] else "identifier"
        msg = str(e["msg"]).removeprefix("Value error, ")
        if field == "birth_date" and "date" in e["type"]:
            msg = "birth date must be a date (YYYY-MM-DD)"
        out.setdefault(field, msg)
    return out


def _patient_data(values: dict[str, str]) -> PatientData:
    return PatientData.model_validate({k: (v or None) for k, v in values.items()})


@router.get("/patients/new")
def patient_new(request: Request, user: PageUser) -> Response:
    patients_service.require_patient_access(user)
    return render(request, "patient_new.html", {"values": {}, "errors": {}})


@router.post("/patients/new")
def patient_create(request: Request, user: PageUser, session: SessionDep,
                   form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    patients_service.require_patient_access(user)
    values = _patient_form_values(form)
    try:
        p = patients_service.create_patient(session, _patient_data(values), user=user)
    except ValidationError as exc:
        return render(request, "patient_new.html",
                      {"values": values, "errors": _patient_errors(exc)}, 422)
    except DomainError as exc:
        return render(request, "patient_new.html",
                      {"values": values, "errors": {"identifier": exc.message}},
                      exc.status_code)
    return _redirect(f"/patients/{p.id}")


@router.get("/patients/{patient_id}")
def patient_page(request: Request, patient_id: Id, user: PageUser, session: SessionDep,
                 show_all: Annotated[bool, Query(alias="all")] = False) -> Response:
    p = patients_service.get_patient_for_user(session, patient_id, user)
    audit.record_access(session, user=user, action="patient.read", entity="patient",
                        entity_id=p.id)
    items, _ = analyses_service.list_patient_analyses(session, p.id, user, limit=500)
    audit.record_list(session, user=user, action="analysis.list", count=len(items),
                      entity="patient", entity_id=p.id)
    current = [a for a in items if a.is_current]
    shown = items if show_all else current
    return render(request, "patient.html", {
        "patient": p, "analyses": shown, "show_all": show_all,
        "hips": hips_service.patient_hips(shown), "n_superseded": len(items) - len(current)})


@router.post("/patients/{patient_id}/delete")
def patient_delete(request: Request, patient_id: Id, user: PageUser, session: SessionDep,
                   form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    patients_service.delete_patient(session, patient_id, user=user)
    return _redirect(f"/patients/{patient_id}" if user.is_admin else "/patients")


@router.post("/patients/{patient_id}/restore")
def patient_restore(request: Request, patient_id: Id, user: PageUser, session: SessionDep,
                    form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    patients_service.restore_patient(session, patient_id, user=user)
    return _redirect(f"/patients/{patient_id}")


# --- analyses ------------------------------------------------------------------------

def parse_analysis_form(form: dict[str, str]) -> tuple[HipInputs | None, dict[str, str]]:
    """Form strings → validated inputs, or per-field messages (field, unit, range).

    Accepts a decimal comma (``60,9``). Necrosis needs all three of its fields or none.
    ``analysis_side`` (``left``/``right``; empty: not given) is the analysed hip (the
    form's ``side`` is the new patient's hip(s) of interest).
    """
    errors: dict[str, str] = {}
    data: dict[str, Any] = {}
    for name, _sym, label in HIP_FIELDS + OPTIONAL_FIELDS:
        raw = form.get(name, "").strip()
        if not raw:
            if name in _REQUIRED:
                errors[name] = f"{label} is required ({_field_info(name)['hint']})"
            continue
        value, message = parse_number(name, label, raw)
        if value is None:
            errors[name] = str(message)
        else:
            data[name] = value
    given = [n for n in _NECROSIS if n in data or form.get(n, "").strip()]
    if given and len(given) < 3:
        for n in _NECROSIS:
            if n not in given:
                errors.setdefault(n, "give all three necrosis values, or none")
    if errors:
        return None, errors
    payload: dict[str, Any] = {k: v for k, v in data.items() if k not in _NECROSIS}
    side = form.get("analysis_side", "").strip()
    if side:
        payload["side"] = side
    if given:
        payload["necrosis"] = {"theta_deg": data["necrosis_theta_deg"],
                               "phi_deg": data["necrosis_phi_deg"],
                               "size_deg": data["necrosis_size_deg"]}
    try:
        return HipInputs.model_validate(payload), {}
    except ValidationError as exc:
        for e in exc.errors():
            loc = [str(x) for x in e["loc"]]
            field = f"necrosis_{loc[1]}" if loc[:1] == ["necrosis"] and len(loc) > 1 \
                else (loc[0] if loc else "form")
            msg = str(e["msg"]).removeprefix("Value error, ")
            if field == "side":
                field, msg = "analysis_side", "analysed hip must be left or right"
            errors.setdefault(field, msg)
        return None, errors


def _inputs_to_form(inputs: dict[str, Any]) -> dict[str, str]:
    out = {k: f"{v:g}" for k, v in inputs.items() if isinstance(v, int | float)}
    n = inputs.get("necrosis")
    if n:
        out.update({f"necrosis_{k}": f"{v:g}" for k, v in n.items()})
    return out


def _form_context(user: Any, patient: Patient | None, previous: Analysis | None,
                  values: dict[str, str], errors: dict[str, str],
                  model_error: str | None = None) -> dict[str, Any]:
    return {
        "patient": patient, "previous": previous, "values": values, "errors": errors,
        "model_error": model_error,
        # a record naming both hips has no default: the form asks for one
        "side_required": patient is not None and patient.side == "both",
        "hip_fields": form_fields(HIP_FIELDS),
        "optional_fields": form_fields(OPTIONAL_FIELDS),
        "show_patient_part": user.may_see_patients and patient is None,
    }


@router.get("/analyses")
def analysis_list(request: Request, user: PageUser, session: SessionDep,
                  page: Annotated[int, Query(ge=1, le=100000)] = 1,
                  show_all: Annotated[bool, Query(alias="all")] = False,
                  sort: Annotated[Literal["date", "identifier", "reading"], Query()] = "date",
                  order: Annotated[Literal["asc", "desc"], Query()] = "desc") -> Response:
    per_page = 25
    if sort == "identifier" and not user.may_see_patients:
        sort = "date"
    items, total = analyses_service.list_analyses_for_user(
        session, user, limit=per_page, offset=(page - 1) * per_page,
        current_only=not show_all, sort=sort, descending=order == "desc")
    audit.record_list(session, user=user, action="analysis.list", count=len(items))

    def query_for(n: int = 1, **change: str) -> str:
        q = {"page": n, "all": "true" if show_all else "", "sort": sort, "order": order}
        q.update(change)
        defaults = {"page": 1, "all": "", "sort": "date", "order": "desc"}
        return "?" + urlencode({k: v for k, v in q.items() if v != defaults[k]})

    return render(request, "analyses.html", {
        "analyses": items, "total": total, "page": page, "show_all": show_all,
        "pages": max(1, math.ceil(total / per_page)), "sort": sort, "order": order,
        "patients": analyses_service.patients_of(session, items, user),
        "query_for": query_for})


@router.get("/analyses/new")
def analysis_new(
    request: Request, user: PageUser, session: SessionDep,
    patient_id: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
    previous_id: Annotated[int | None, Query(ge=1, le=2**31 - 1)] = None,
    side: Annotated[Literal["left", "right"] | None, Query()] = None,
) -> Response:
    previous = (analyses_service.get_analysis_for_user(session, previous_id, user)
                if previous_id else None)
    if previous is not None and previous.patient_id is not None:
        patient_id = previous.patient_id
    patient = (patients_service.get_patient_for_user(session, patient_id, user)
               if patient_id else None)
    # the form shows the patient (and the measurements being corrected): reads
    if previous is not None:
        audit.record(session, user=user, action="analysis.read_for_correction",
                     entity="analysis", entity_id=previous.id)
    if patient is not None:
        audit.record(session, user=user, action="patient.read", entity="patient",
                     entity_id=patient.id)
    if previous is not None or patient is not None:
        session.commit()
    values = _inputs_to_form(previous.inputs) if previous is not None else {}
    # the side preselected: asked for (the patient page's "analyse the left hip"), else
    # the default an empty choice would get (the predecessor's, the patient's one hip)
    try:
        values["analysis_side"] = side or analyses_service.resolve_side(
            None, patient=patient, previous=previous) or ""
    except InvalidInput:
        values["analysis_side"] = ""
    # "Change" on a superseded analysis: its values, as a correction of the current one
    current = _retarget(session, previous, user) if previous is not None else None
    ctx = _form_context(user, patient, current or previous, values, {})
    ctx.update(_retargeted(previous, current, refused=False) if previous and current
               else _source_note(previous))
    return render(request, "analysis_form.html", ctx)


def _source_note(previous: Analysis | None) -> dict[str, Any]:
    """What the form says about the analysis being changed: superseded in its source
    archive (an imported record), if so."""
    if previous is None:
        return {}
    return {"source_superseded": bool(previous.superseded_in_source)}


def _retarget(session: Any, previous: Analysis, user: Any) -> Analysis | None:
    """The current analysis to correct instead of a superseded ``previous`` (None when
    ``previous`` is current, or its successor is not visible)."""
    if previous.superseded_by is None:
        return None
    current = analyses_service.current_version(session, previous, user)
    return current if current is not None and current.id != previous.id else None


def _retargeted(old: Analysis, current: Analysis, *, refused: bool) -> dict[str, Any]:
    return {"superseded_note": {"previous_id": old.id, "by": old.superseded_by},
            "current": current, "retargeted": refused}


@router.post("/analyses/new")
def analysis_create(request: Request, user: PageUser, session: SessionDep,
                    form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))

    def _int(name: str) -> int | None:
        return whole_number(form.get(name, ""), low=1, high=2**31)

    previous_id = _int("previous_id")
    previous = (analyses_service.get_analysis_for_user(session, previous_id, user)
                if previous_id else None)
    patient_id = previous.patient_id if previous is not None else _int("patient_id")
    patient = (patients_service.get_patient_for_user(session, patient_id, user)
               if patient_id else None)
    values = {k: form.get(k, "") for k, _, _ in HIP_FIELDS + OPTIONAL_FIELDS}
    values.update(_patient_form_values(form))
    values["analysis_side"] = form.get("analysis_side", "").strip()[:16]

    def again(errors: dict[str, str], model_error: str | None = None) -> Response:
        ctx = _form_context(user, patient, previous, values, errors, model_error)
        ctx.update(_source_note(previous))
        return render(request, "analysis_form.html", ctx, 422)

    inputs, errors = parse_analysis_form(form)
    new_patient: PatientData | None = None
    if patient is None and user.may_see_patients and values.get("identifier"):
        existing = patients_service.find_by_identifier(session, values["identifier"], user)
        if existing is not None:
            patient = existing
        else:
            try:
                new_patient = _patient_data(_patient_form_values(form))
            except ValidationError as exc:
                errors.update(_patient_errors(exc))
    if inputs is None or errors:
        return again(errors)
    try:  # a side is needed where the patient's record names both hips
        analyses_service.resolve_side(
            inputs.side, previous=previous,
            patient=patient if new_patient is None else Patient(side=new_patient.side))
    except InvalidInput as exc:
        return again({"analysis_side": exc.message})
    try:
        analyses_service.compute_only(inputs)  # check validity before storing a patient
    except ModelDomainError as exc:
        return again({}, str(exc))
    if new_patient is not None:
        try:
            patient = patients_service.create_patient(session, new_patient, user=user)
        except DomainError as exc:
            return again({"identifier": exc.message})
    try:
        a = analyses_service.create_analysis(
            session, inputs, user=user, patient_id=patient.id if patient else None,
            previous_id=previous.id if previous else None)
    except Conflict as exc:
        if previous is None:
            raise
        return _correction_refused(request, session, user, patient, previous, values, exc)
    return _redirect(f"/analyses/{a.id}")


def _correction_refused(request: Request, session: Any, user: Any, patient: Patient | None,
                        previous: Analysis, values: dict[str, str],
                        exc: Conflict) -> Response:
    """The form again (409) with what was typed when the analysis being changed was
    corrected by someone else (before or meanwhile): it now changes the current
    analysis, and says so; any other conflict (a deleted patient) is said above it."""
    session.rollback()
    session.expire(previous, ["superseded_by"])
    current = _retarget(session, previous, user)
    if current is None:
        ctx = _form_context(user, patient, previous, values, {})
        ctx["conflict"] = exc.message
        return render(request, "analysis_form.html", ctx, 409)
    ctx = _form_context(user, patient, current, values, {})
    ctx.update(_retargeted(previous, current, refused=True))
    return render(request, "analysis_form.html", ctx, 409)


def _audit_read(session: Any, user: Any, a: Analysis, action: str) -> None:
    audit.record_access(session, user=user, action=action, entity="analysis", entity_id=a.id)


@router.get("/analyses/{analysis_id}")
def analysis_page(request: Request, analysis_id: Id, user: PageUser,
                  session: SessionDep) -> Response:
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    _audit_read(session, user, a, "analysis.read")
    # the report and its PDF are the likely next clicks
    reports.prefetch_figures(a)
    reports.prefetch_report(a, user, new_session=get_database(request).session,
                            env=request.app.state.templates.env,
                            base_dir=request.app.state.settings.static_dir.parent)
    ctx = reports.report_context(session, a, user, pngs=False)
    ctx["history"] = analyses_service.history(session, a, user)
    return render(request, "analysis.html", ctx)


@router.get("/analyses/{analysis_id}/report")
def analysis_report(request: Request, analysis_id: Id, user: PageUser,
                    session: SessionDep) -> Response:
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    _audit_read(session, user, a, "analysis.report")
    return render(request, "report.html", {**reports.report_context(session, a, user),
                                           "for_pdf": False})


@router.get("/analyses/{analysis_id}/report.pdf")
def analysis_report_pdf(request: Request, analysis_id: Id, user: PageUser,
                        session: SessionDep) -> Response:
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    _audit_read(session, user, a, "analysis.report_pdf")
    pdf = reports.report_pdf(request.app.state.templates.env, session, a, user,
                             base_dir=request.app.state.settings.static_dir.parent)
    return attachment(pdf, "application/pdf", f"hipstress-analysis-{a.id}.pdf")


_EXPORTS = {"json": (reports.export_json, "application/json"),
            "csv": (reports.export_csv, "text/csv; charset=utf-8")}


@router.get("/analyses/{analysis_id}/export.{fmt}")
def analysis_export(analysis_id: Id, fmt: Literal["json", "csv"], user: PageUser,
                    session: SessionDep) -> Response:
    """The stored analysis as a file other programs read (JSON, or CSV rows
    ``quantity,value,unit``) and the import reads back (with the patient block)."""
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    _audit_read(session, user, a, f"analysis.export_{fmt}")
    writer, media_type = _EXPORTS[fmt]
    body = writer(archive.saved_analysis(session, a, user))  # importable again
    return attachment(body.encode(), media_type, f"hipstress-analysis-{a.id}.{fmt}")

