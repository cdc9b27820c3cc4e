"""Pages of the archive: upload a saved analysis to a patient, save a whole patient.

The upload is a multipart form on the patient page (CSRF token like every form); a
rejected file re-renders the patient page with the reason beside the form.
"""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, Path, Request
from fastapi.responses import RedirectResponse, Response
from sqlalchemy.orm import Session
from starlette.datastructures import UploadFile

from app.api.deps import PageUser, SessionDep
from app.core.db import get_database
from app.core.uploads import declared_length
from app.models import Patient, User
from app.services import analyses as analyses_service
from app.services import archive
from app.services import hips as hips_service
from app.services import patients as patients_service
from app.services.archive_history import AlreadyImported
from app.services.errors import DomainError
from app.web.render import attachment, check_csrf, render
from hipmodel.validation import ModelDomainError

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

Id = Annotated[int, Path(ge=1, le=2**31 - 1)]
_FORM_OVERHEAD = 64 * 1024  # multipart boundaries and the other fields


def _patient_page(request: Request, session: Session, user: User, p: Patient,
                  error: str, status_code: int, existing: int | None = None) -> Response:
    # The patient page as pages.patient_page renders it, with the upload's error (and,
    # for a file imported before, the analysis that import made).
    items, _ = analyses_service.list_patient_analyses(session, p.id, user, limit=500)
    current = [a for a in items if a.is_current]
    return render(request, "patient.html", {
        "patient": p, "analyses": current, "show_all": False,
        "hips": hips_service.patient_hips(current),
        "n_superseded": len(items) - len(current), "import_error": error,
        "import_existing": existing}, status_code)


def _import_into(request: Request, session: Session, user: User, patient_id: int,
                 data: bytes | None, kind: str | None, too_large: bool = False) -> Response:
    # The blocking part of the upload (database work), run off the event loop.
    p = patients_service.get_patient_for_user(session, patient_id, user)
    if too_large:
        return _patient_page(request, session, user, p, archive.FileTooLarge().message, 413)
    if data is None:
        return _patient_page(request, session, user, p, "choose a file to import", 422)
    try:
        saved, kind = archive.parse_analysis_file(data, kind)
        a = archive.import_analysis(session, saved, kind, user=user, patient_id=p.id)
    except ModelDomainError as exc:
        return _patient_page(request, session, user, p, str(exc), 422)
    except AlreadyImported as exc:
        return _patient_page(request, session, user, p,
                             "this file was already imported for this patient", 409,
                             existing=exc.analysis_id)
    except DomainError as exc:
        return _patient_page(request, session, user, p, exc.message, exc.status_code)
    return RedirectResponse(f"/analyses/{a.id}", status_code=303)


@router.post("/patients/{patient_id}/import")
async def patient_import_analysis(request: Request, patient_id: Id, user: PageUser,
                                  session: SessionDep) -> Response:
    """Import a saved analysis (JSON or CSV) into this patient; to its page on success."""
    db = get_database(request)
    length = declared_length(request)
    if length is not None and length > archive.MAX_FILE_BYTES + _FORM_OVERHEAD:
        # Refused before the form is parsed (which would spool the whole upload to disk);
        # nothing is read or stored, so the missing CSRF check changes nothing.
        return await db.run(_import_into, request, session, user, patient_id, None, None,
                            too_large=True)
    form = await request.form(max_files=1, max_fields=5)
    token = form.get("csrf_token")
    check_csrf(request, token if isinstance(token, str) else None)
    upload = form.get("file")
    data: bytes | None = None
    kind = None
    if isinstance(upload, UploadFile):
        data = await upload.read(archive.MAX_FILE_BYTES + 1)
        name = (upload.filename or "").lower()
        kind = "csv" if name.endswith(".csv") else "json" if name.endswith(".json") else None
    return await db.run(_import_into, request, session, user, patient_id, data, kind)


@router.get("/patients/{patient_id}/export")
def patient_export(patient_id: Id, user: PageUser, session: SessionDep) -> Response:
    """The whole patient as one JSON file (``POST /api/v1/patients/import`` reads it)."""
    body = archive.patient_file(session, patient_id, user)
    text = json.dumps(body, indent=2, ensure_ascii=False) + "\n"
    return attachment(text.encode(), "application/json",
                      f"hipstress-patient-{patient_id}.json")
