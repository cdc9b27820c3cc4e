"""Archive import and export: a saved analysis (JSON or CSV) and whole patients.

``POST /api/v1/analyses/import``, ``GET /api/v1/patients/{id}/export`` and
``POST /api/v1/patients/import``; the work is done by :mod:`app.services.archive`.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Request, status
from fastapi.responses import JSONResponse, Response
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from app.api.deps import CurrentUser, SessionDep
from app.api.errors import clean_errors, responses
from app.api.schemas import AnalysisPublic, PatientPublic
from app.core.db import get_database
from app.core.uploads import read_limited
from app.services import archive
from app.services.analyses import analysis_public

__all__ = ["router"]

router = APIRouter(tags=["archive"])

PatientId = Annotated[int, Path(ge=1, le=2**31 - 1, description="patient id")]

_ANALYSIS_FILE = {
    "type": "object",
    "description": "the file \"Save JSON\" writes (or GET /api/v1/analyses/{id})",
    "required": ["model_version", "inputs", "results"],
    "properties": {
        "format": {"type": "string", "enum": [archive.FORMAT_ANALYSIS]},
        "id": {"type": "integer"},
        "created_at": {"type": "string", "format": "date-time"},
        "model_version": {"type": "string"},
        "inputs": {"$ref": "#/components/schemas/HipInputs"},
        "results": {"type": "object"},
        "patient": {"$ref": "#/components/schemas/PatientData"},
    },
}
_PATIENT_FILE = {
    "type": "object",
    "description": "the file GET /api/v1/patients/{id}/export writes",
    "required": ["format", "patient", "analyses"],
    "properties": {
        "format": {"type": "string", "enum": [archive.FORMAT_PATIENT]},
        "patient": {"$ref": "#/components/schemas/PatientData"},
        "analyses": {"type": "array", "items": _ANALYSIS_FILE},
    },
}


class PatientImported(BaseModel):
    """The imported patient and its analyses (oldest first, links remapped)."""

    patient: PatientPublic
    analyses: list[AnalysisPublic] = Field(
        description="each with provenance: original id and the differences found")


async def _body(request: Request) -> bytes:
    data = await read_limited(request, archive.MAX_FILE_BYTES)
    if data is None:
        raise archive.FileTooLarge()
    return data


def _rejected(exc: archive.FileRejected) -> Response:
    # The shape of the API's other validation errors (field, unit and range in msg).
    return JSONResponse({"detail": clean_errors(exc.errors)}, status_code=422)


def _kind(request: Request) -> str | None:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype in ("text/csv", "application/csv"):
        return "csv"
    if ctype == "application/json" or ctype.endswith("+json"):
        return "json"
    return None  # guessed from the first bytes


@router.post(
    "/api/v1/analyses/import", response_model=AnalysisPublic,
    status_code=status.HTTP_201_CREATED,
    responses=responses(401, 403, 404, 409, 413, 422),
    summary="Import a saved analysis (JSON or CSV) as a new, recomputed analysis",
    openapi_extra={"requestBody": {"required": True, "content": {
        "application/json": {"schema": _ANALYSIS_FILE},
        "text/csv": {"schema": {"type": "string",
                                "description": "the file \"Save CSV\" writes"}},
    }}},
)
async def import_analysis(request: Request, user: CurrentUser, session: SessionDep) -> Any:
    """Import the file "Save JSON" or "Save CSV" wrote (at most 2 MiB; send the CSV as
    ``text/csv``). The inputs are recomputed by the current model; the file's results are not
    stored but compared: ``provenance.differences`` lists the quantities whose value
    differs beyond a relative tolerance of 1e-9, with the old and new value.

    With a ``patient`` block the analysis goes to the patient of that identifier
    (compared ignoring case and surrounding blanks; created if missing; clinicians and
    administrators only); without one it is stored without patient. Nothing is stored
    when the file is rejected (422) or conflicts (409): a file already imported for that
    patient (the message names the analysis it became), or a patient block whose
    identifier is a stored patient's but whose name, sex or birth date differ.

    The analysis of a file saved while superseded is imported as superseded
    (``superseded_in_source``): it never counts as current (``current_only``)."""
    data = await _body(request)
    try:
        saved, kind = await run_in_threadpool(archive.parse_analysis_file, data,
                                              _kind(request))
        a = await get_database(request).run(archive.import_analysis, session, saved, kind,
                                            user=user, channel="api")
    except archive.FileRejected as exc:
        return _rejected(exc)
    return analysis_public(a)


@router.get(
    "/api/v1/patients/{patient_id}/export",
    responses={**responses(401, 403, 404, 422), 200: {
        "description": "the patient record and every analysis, as one file",
        "content": {"application/json": {"schema": _PATIENT_FILE}}}},
    response_class=JSONResponse,
    summary="Export a whole patient as one file",
)
async def export_patient(request: Request, patient_id: PatientId, user: CurrentUser,
                         session: SessionDep) -> Response:
    """The patient record (identifier and personal fields) and every analysis, oldest
    first, with their correction links; ``POST /api/v1/patients/import`` reads it."""
    body = await get_database(request).run(archive.patient_file, session, patient_id, user,
                                           channel="api")
    return JSONResponse(body, headers={
        "Content-Disposition": f'attachment; filename="hipstress-patient-{patient_id}.json"'})


@router.post(
    "/api/v1/patients/import", response_model=PatientImported,
    status_code=status.HTTP_201_CREATED,
    responses=responses(401, 403, 409, 413, 422),
    summary="Import a whole-patient file",
    openapi_extra={"requestBody": {"required": True, "content": {
        "application/json": {"schema": _PATIENT_FILE}}}},
)
async def import_patient(request: Request, user: CurrentUser, session: SessionDep) -> Any:
    """Create the patient of the file and every analysis, recomputed, with the
    correction links remapped to the new ids — all in one transaction (at most 2 MiB).
    409 when a patient with the identifier exists; 422 (nothing stored) for a damaged
    file or an analysis outside the model's validity."""
    data = await _body(request)
    try:
        saved = await run_in_threadpool(archive.parse_patient_file, data)
        p, items = await get_database(request).run(archive.import_patient, session, saved,
                                                   user=user, channel="api")
    except archive.FileRejected as exc:
        return _rejected(exc)
    return {"patient": p, "analyses": [analysis_public(a) for a in items]}
