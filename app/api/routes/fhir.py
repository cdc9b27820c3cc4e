"""HL7 FHIR R4B: ``GET /api/v1/analyses/{id}/fhir`` (Bundle), ``POST /api/v1/fhir``
(Patient or transaction Bundle) and the CodeSystem at ``/fhir/CodeSystem/hipstress``."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import JSONResponse

from app.api.deps import CurrentUser, SessionDep
from app.api.errors import responses
from app.core.db import get_database
from app.core.jsonbody import JsonTooDeep, loads_bounded
from app.services import analyses as analyses_service
from app.services import audit, fhir, reports
from app.services.errors import DomainError
from hipmodel.validation import ModelDomainError

__all__ = ["router", "public_router"]

router = APIRouter(prefix="/api/v1", tags=["fhir"])
#: Unauthenticated: the CodeSystem is public terminology, no patient data.
public_router = APIRouter(tags=["fhir"])

AnalysisId = Annotated[int, Path(ge=1, le=2**31 - 1, description="analysis id")]

_FHIR_OBJECT = {"content": {fhir.FHIR_JSON: {"schema": {"type": "object"}},
                            "application/json": {"schema": {"type": "object"}}}}
_OUTCOME = {"description": "An OperationOutcome naming the element (FHIRPath) and why; "
                           "nothing is stored",
            "content": {fhir.FHIR_JSON: {"schema": {"type": "object"}},
                        "application/json": {"schema": {"type": "object"}}}}


def _fhir(body: dict[str, Any], status_code: int = 200) -> JSONResponse:
    return JSONResponse(body, status_code=status_code, media_type=fhir.FHIR_JSON)


def _base_url(request: Request) -> str:
    # The configured address (HIPSTRESS_PUBLIC_URL), not request.base_url: the Host
    # header is the client's to choose, and identifiers must not change with it.
    return str(request.app.state.settings.fhir_base_url)


@router.get("/analyses/{analysis_id}/fhir",
            responses={**responses(401, 404, 422),
                       200: {"description": "FHIR R4B Bundle (collection): Patient, "
                                            "Observation, DiagnosticReport", **_FHIR_OBJECT}},
            response_class=JSONResponse, summary="An analysis as a FHIR R4B Bundle")
def analysis_fhir(analysis_id: AnalysisId, request: Request, user: CurrentUser,
                  session: SessionDep) -> JSONResponse:
    """The stored analysis as a ``collection`` Bundle; the DiagnosticReport carries the
    reading and the PDF report. See ``docs/integration.md`` for the profile."""
    a = analyses_service.get_analysis_for_user(session, analysis_id, user)
    audit.record_access(session, user=user, action="analysis.fhir", entity="analysis",
                        entity_id=a.id, channel="api")
    pdf = reports.report_pdf(request.app.state.templates.env, session, a, user,
                             base_dir=request.app.state.settings.static_dir.parent)
    bundle = fhir.analysis_bundle(
        session, a, user, pdf=pdf, base_url=_base_url(request),
        identifier_system=request.app.state.settings.fhir_identifier_system)
    return _fhir(bundle)


@router.post("/fhir",
             responses={**responses(401),
                        200: {"description": "transaction-response Bundle with the "
                                             "references of the stored resources",
                              **_FHIR_OBJECT},
                        403: _OUTCOME, 404: _OUTCOME, 409: _OUTCOME, 422: _OUTCOME},
             response_class=JSONResponse,
             openapi_extra={"requestBody": {
                 "required": True, "description": "a FHIR R4B Patient, or a Bundle of type "
                 "transaction with one Patient and at most one Observation",
                 **_FHIR_OBJECT}},
             summary="Import a FHIR Patient or transaction Bundle")
async def import_fhir(request: Request, user: CurrentUser, session: SessionDep) -> JSONResponse:
    """Create or complete the patient (by identifier) and, with an Observation of the
    radiograph parameters, compute and store the analysis — all or nothing."""
    raw = await request.body()
    try:
        body = loads_bounded(raw)
    except JsonTooDeep as exc:
        return _fhir(fhir.operation_outcome([("", f"the body is refused: {exc}")],
                                            code="structure"), 422)
    except (ValueError, UnicodeDecodeError) as exc:
        return _fhir(fhir.operation_outcome([("", f"the body is not JSON: {exc}")],
                                            code="structure"), 422)
    settings = request.app.state.settings
    try:
        out = await get_database(request).run(
            fhir.import_resource, session, body, user=user,
            identifier_system=settings.fhir_identifier_system, base_url=_base_url(request))
    except fhir.FhirInvalid as exc:
        return _fhir(fhir.operation_outcome(exc.issues), exc.status_code)
    except ModelDomainError as exc:  # the hip lies outside the model's validity
        return _fhir(fhir.operation_outcome([("Observation.component", str(exc))]), 422)
    except DomainError as exc:  # no patient access (403), duplicate (409), ...
        code = {403: "forbidden", 409: "conflict"}.get(exc.status_code, "invalid")
        return _fhir(fhir.operation_outcome([("", exc.message)], code=code), exc.status_code)
    return _fhir(out)


@public_router.get("/fhir/CodeSystem/hipstress",
                   responses={200: {"description": "FHIR R4B CodeSystem", **_FHIR_OBJECT}},
                   response_class=JSONResponse, summary="The HIPSTRESS CodeSystem")
def codesystem() -> JSONResponse:
    """Every code of the HIPSTRESS FHIR profile (public, no authentication)."""
    return _fhir(fhir.codesystem())
