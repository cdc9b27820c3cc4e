"""The Edit page of a patient (:mod:`app.services.patient_edit`).

The form carries the record's version (its ETag) and the values it was opened with: a
submit made after someone else changed the record is refused (412), keeps what was typed
and shows which fields changed meanwhile, old and new value side by side.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Path, Request
from fastapi.responses import RedirectResponse, Response
from pydantic import ValidationError

from app.api.deps import PageUser, SessionDep
from app.models import Patient, User
from app.services import audit, patient_edit
from app.services import patients as patients_service
from app.services.errors import DomainError, PreconditionFailed
from app.services.patient_edit import EDITABLE, PatientPatch
from app.web.render import check_csrf, render

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

Id = Annotated[int, Path(ge=1, le=2**31 - 1)]
_LABELS = {"identifier": "Identifier (MRN)", "name": "Name", "sex": "Sex",
           "birth_date": "Birth date", "side": "Hip examined", "notes": "Notes"}


async def _form(request: Request) -> dict[str, str]:
    form = await request.form()
    return {k: v for k, v in form.items() if isinstance(v, str)}


FormData = Annotated[dict[str, str], Depends(_form)]


def _as_text(snap: dict[str, Any]) -> dict[str, str]:
    return {k: "" if v is None else str(v) for k, v in snap.items()}


def _page(request: Request, p: Patient, values: dict[str, str], *,
          errors: dict[str, str] | None = None, meanwhile: list[dict[str, str]] | None = None,
          status_code: int = 200) -> Response:
    return render(request, "patient_edit.html", {
        "patient": p, "values": values, "errors": errors or {},
        "meanwhile": meanwhile or [], "version": patient_edit.etag(p).strip('"'),
        "original": _as_text(patient_edit.snapshot(p))}, status_code)


def _errors(exc: ValidationError) -> dict[str, str]:
    out: dict[str, str] = {}
    for e in exc.errors():
        field = str(e["loc"][0]) if e["loc"] else "form"
        msg = str(e["msg"]).removeprefix("Value error, ")
        if field == "birth_date" and "date" in e["type"]:
            msg = "birth date must be a date (YYYY-MM-DD)"
        out.setdefault(field, f"{_LABELS.get(field, field)}: {msg}")
    return out


def _changed_meanwhile(form: dict[str, str], p: Patient) -> list[dict[str, str]]:
    now = _as_text(patient_edit.snapshot(p))
    return [{"field": f, "label": _LABELS[f], "old": form.get(f"orig_{f}", ""),
             "new": now[f]} for f in EDITABLE if form.get(f"orig_{f}", "") != now[f]]


@router.get("/patients/{patient_id}/edit")
def patient_edit_page(request: Request, patient_id: Id, user: PageUser,
                      session: SessionDep) -> Response:
    p = patients_service.get_patient_for_user(session, patient_id, user)
    # the form shows the patient's record: a read
    audit.record_access(session, user=user, action="patient.read", entity="patient",
                        entity_id=p.id)
    return _page(request, p, _as_text(patient_edit.snapshot(p)))


def _patch(values: dict[str, str], user: User) -> PatientPatch:
    fields = EDITABLE if user.is_admin else EDITABLE[1:]  # the identifier: admins only
    return PatientPatch.model_validate({f: values[f] or None for f in fields})


@router.post("/patients/{patient_id}/edit")
def patient_edit_save(request: Request, patient_id: Id, user: PageUser,
                      session: SessionDep, form: FormData) -> Response:
    check_csrf(request, form.get("csrf_token"))
    p = patients_service.get_patient_for_user(session, patient_id, user)
    values = {f: form.get(f, "").strip() for f in EDITABLE}
    if not user.is_admin:
        values["identifier"] = p.identifier
    try:
        patient_edit.update_patient(session, p.id, _patch(values, user), user=user,
                                    if_match=form.get("version") or None)
    except ValidationError as exc:
        return _page(request, p, values, errors=_errors(exc), status_code=422)
    except PreconditionFailed:
        session.refresh(p)
        return _page(request, p, values, meanwhile=_changed_meanwhile(form, p),
                     status_code=412)
    except DomainError as exc:
        session.rollback()
        field = getattr(exc, "field", None) or (
            "identifier" if "identifier" in exc.message else "form")
        return _page(request, p, values, errors={field: exc.message},
                     status_code=exc.status_code)
    return RedirectResponse(f"/patients/{p.id}", status_code=303)
