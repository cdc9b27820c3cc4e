"""``/api/v1/patients``: create, search and read patients; their analyses."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request, status

from app.api.deps import CurrentUser, SessionDep
from app.api.errors import responses
from app.api.schemas import AnalysisCreate, AnalysisPublic, Page, PatientPublic
from app.core.db import get_database
from app.schemas.text import SafeText
from app.services import analyses as analyses_service
from app.services import audit
from app.services import patients as patients_service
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


@router.get("/{patient_id}", response_model=PatientPublic,
            responses=responses(401, 403, 404, 422), summary="Read a patient")
async def read_patient(request: Request, patient_id: PatientId, user: CurrentUser,
                       session: SessionDep) -> Any:
    """One patient record."""
    db = get_database(request)
    p = await db.run(patients_service.get_patient_for_user, session, patient_id, user)
    await db.run(audit.record_access, session, user=user, action="patient.read",
                 entity="patient", entity_id=p.id, channel="api")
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
