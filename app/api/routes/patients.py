"""``/api/v1/patients``: create, search, read and change patients; their analyses."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Path, Query, Request, Response, status

from app.api.deps import CurrentUser, SessionDep
from app.api.errors import responses
from app.api.schemas import AnalysisCreate, AnalysisPublic, Page, PatientPublic
from app.core.db import get_database
from app.schemas.text import SafeText
from app.services import analyses as analyses_service
from app.services import audit, patient_edit
from app.services import patients as patients_service
from app.services.patient_edit import PatientPatch
from app.services.patients import PatientData

__all__ = ["router"]

router = APIRouter(prefix="/api/v1/patients", tags=["patients"])

PatientId = Annotated[int, Path(ge=1, le=2**31 - 1, description="patient id")]
Limit = Annotated[int, Query(ge=1, le=100, description="page size")]
Offset = Annotated[int, Query(ge=0, le=2**31 - 1, description="records to skip")]


@router.post("", response_model=PatientPublic, status_code=status.HTTP_201_CREATED,
             responses=responses(401, 403, 409, 422), summary="Create a patient")
async def create_patient(request: Request, data: PatientData, user: CurrentUser,
                         session: SessionDep) -> Any:
    """Create a patient record. The identifier (MRN) must be unique (409 otherwise)."""
    return await get_database(request).run(
        patients_service.create_patient, session, data, user=user, channel="api")


@router.get("", response_model=Page[PatientPublic], responses=responses(401, 403, 422),
            summary="Search patients")
async def search_patients(
    request: Request,
    user: CurrentUser,
    session: SessionDep,
    query: Annotated[SafeText | None, Query(
        max_length=200,
        description="part of the identifier or of the name (accents and case ignored)")]
    = None,
    limit: Limit = 20,
    offset: Offset = 0,
) -> Any:
    """Patients whose identifier or name contains ``query`` (the name compared without
    accents and case: ``ziga`` finds "Žiga Šimenc")."""
    db = get_database(request)
    items, total = await db.run(
        patients_service.search_patients, session, user, query=query, limit=limit,
        offset=offset)
    await db.run(audit.record_list, session, user=user, action="patient.list",
                 count=len(items), channel="api")
    return {"items": items, "total": total, "limit": limit, "offset": offset}


_ETAG = {"ETag": {"description": "version of the record: send it as If-Match with "
                                  "PATCH", "schema": {"type": "string"}}}


@router.get("/{patient_id}", response_model=PatientPublic,
            responses={**responses(401, 403, 404, 422),
                       200: {"description": "The patient record", "headers": _ETAG}},
            summary="Read a patient")
async def read_patient(request: Request, response: Response, patient_id: PatientId,
                       user: CurrentUser, session: SessionDep) -> Any:
    """One patient record; the ``ETag`` header is its version (for ``PATCH``)."""
    db = get_database(request)
    p = await db.run(patients_service.get_patient_for_user, session, patient_id, user)
    await db.run(audit.record_access, session, user=user, action="patient.read",
                 entity="patient", entity_id=p.id, channel="api")
    response.headers["ETag"] = patient_edit.etag(p)
    return p


@router.patch("/{patient_id}", response_model=PatientPublic,
              responses={**responses(401, 403, 404, 409, 412, 422),
                         200: {"description": "The changed record", "headers": _ETAG}},
              summary="Change a patient's personal data")
async def update_patient(
    request: Request, response: Response, patient_id: PatientId, body: PatientPatch,
    user: CurrentUser, session: SessionDep,
    if_match: Annotated[str | None, Header(
        alias="If-Match", max_length=1000,
        description="the ETag of GET /api/v1/patients/{id}: refused with 412 when the "
                    "record changed since")] = None,
) -> Any:
    """Change the fields sent (name, sex, birth date, side, notes; the identifier for
    administrators only, 403 otherwise); a field left out stays, ``null`` clears it.
    The same rules as for creating a patient apply (422 naming the field). With
    ``If-Match`` (recommended) the change is refused with 412 when the record changed
    since it was read. Each changed field is audited as ``patient.update.<field>``
    (which field, never its value). 409: the new identifier is another patient's, or
    the record is deleted."""
    db = get_database(request)
    await db.run(patient_edit.update_patient, session, patient_id, body, user=user,
                 if_match=if_match, channel="api")
    p = await db.run(patients_service.get_patient_for_user, session, patient_id, user)
    response.headers["ETag"] = patient_edit.etag(p)
    return p


@router.post("/{patient_id}/analyses", response_model=AnalysisPublic,
             status_code=status.HTTP_201_CREATED,
             responses=responses(401, 403, 404, 409, 422),
             summary="Compute and store an analysis for a patient")
async def create_analysis(request: Request, patient_id: PatientId, body: AnalysisCreate,
                          user: CurrentUser, session: SessionDep) -> Any:
    """Compute (same as ``/compute``) and store an analysis of this patient.

    With ``previous_id`` the new analysis is recorded as a correction of that earlier one,
    which stays unchanged.
    """
    a = await get_database(request).run(
        analyses_service.create_analysis, session, body.hip_inputs(), user=user,
        patient_id=patient_id, previous_id=body.previous_id, channel="api")
    return analyses_service.analysis_public(a)


@router.get("/{patient_id}/analyses", response_model=Page[AnalysisPublic],
            responses=responses(401, 403, 404, 422), summary="List a patient's analyses")
async def list_analyses(request: Request, patient_id: PatientId, user: CurrentUser,
                        session: SessionDep, limit: Limit = 20, offset: Offset = 0,
                        current_only: Annotated[bool, Query(
                            description="leave out superseded analyses")] = False) -> Any:
    """The analyses of one patient: current ones first (newest first), then superseded
    ones (``superseded_by`` set)."""
    db = get_database(request)
    items, total = await db.run(
        analyses_service.list_patient_analyses, session, patient_id, user, limit=limit,
        offset=offset, current_only=current_only)
    await db.run(audit.record_list, session, user=user, action="analysis.list",
                 count=len(items), entity="patient", entity_id=patient_id, channel="api")
    return {"items": [analyses_service.analysis_public(a) for a in items], "total": total,
            "limit": limit, "offset": offset}
