"""``/api/v1/analyses``: stored analyses, their report PDF."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request, status
from fastapi.responses import Response

from app.api.deps import CurrentUser, SessionDep
from app.api.errors import responses
from app.api.schemas import AnalysisCreate, AnalysisPublic, Page
from app.core.db import get_database
from app.core.downloads import attachment
from app.services import analyses as analyses_service
from app.services import audit, reports

__all__ = ["router"]

router = APIRouter(prefix="/api/v1/analyses", tags=["analyses"])

CurrentOnly = Annotated[bool, Query(description="leave out superseded analyses")]
AnalysisId = Annotated[int, Path(ge=1, le=2**31 - 1, description="analysis id")]


@router.post("", response_model=AnalysisPublic, status_code=status.HTTP_201_CREATED,
             responses=responses(401, 403, 404, 409, 422),
             summary="Compute and store an analysis without a patient")
async def create_anonymous(request: Request, body: AnalysisCreate, user: CurrentUser,
                           session: SessionDep) -> Any:
    """Store an analysis not attached to a patient (e.g. research); with ``previous_id``
    it inherits that analysis's patient."""
    a = await get_database(request).run(
        analyses_service.create_analysis, session, body.hip_inputs(), user=user,
        previous_id=body.previous_id, channel="api")
    return analyses_service.analysis_public(a)


@router.get("", response_model=Page[AnalysisPublic], responses=responses(401, 422),
            summary="List the analyses visible to the caller")
async def list_analyses(request: Request, user: CurrentUser, session: SessionDep,
                  limit: Annotated[int, Query(ge=1, le=100)] = 20,
                  offset: Annotated[int, Query(ge=0, le=2**31 - 1)] = 0,
                  current_only: CurrentOnly = False) -> Any:
    """Current analyses first (newest first), then superseded ones (``superseded_by``
    set); ``current_only=true`` leaves those out."""
    db = get_database(request)
    items, total = await db.run(
        analyses_service.list_analyses_for_user, session, user, limit=limit, offset=offset,
        current_only=current_only)
    await db.run(audit.record_list, session, user=user, action="analysis.list",
                 count=len(items), channel="api")
    return {"items": [analyses_service.analysis_public(a) for a in items], "total": total,
            "limit": limit, "offset": offset}


@router.get("/{analysis_id}", response_model=AnalysisPublic,
            responses=responses(401, 404, 422), summary="Read a stored analysis")
async def read_analysis(request: Request, analysis_id: AnalysisId, user: CurrentUser,
                        session: SessionDep) -> Any:
    """``{id, patient_id, created_at, created_by, inputs, results, model_version}``."""
    db = get_database(request)
    a = await db.run(analyses_service.get_analysis_for_user, session, analysis_id, user)
    await db.run(audit.record_access, session, user=user, action="analysis.read",
                 entity="analysis", entity_id=a.id, channel="api")
    return analyses_service.analysis_public(a)


@router.get(
    "/{analysis_id}/report.pdf",
    responses={**responses(401, 404, 422),
               200: {"content": {"application/pdf": {}}, "description": "A4 report"}},
    response_class=Response,
    summary="The printable report as PDF",
)
def report_pdf(analysis_id: AnalysisId, request: Request, user: CurrentUser,
               session: SessionDep) -> Response:
    """One A4 page: patient header, inputs, results, drawing, reading, model version."""
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    audit.record_access(session, user=user, action="analysis.report_pdf", entity="analysis",
                        entity_id=a.id, channel="api")
    pdf = reports.report_pdf(request.app.state.templates.env, session, a, user,
                             base_dir=request.app.state.settings.static_dir.parent)
    return attachment(pdf, "application/pdf", f"hipstress-analysis-{a.id}.pdf")
