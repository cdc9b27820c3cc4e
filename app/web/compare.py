"""The comparison page: two analyses side by side (inputs, results, readings) with the
differences, e.g. a hip before and after an operation."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from app.api.deps import PageUser, SessionDep
from app.models import Patient
from app.services import analyses as analyses_service
from app.services import audit
from app.services import hips as hips_service
from app.services.errors import InvalidInput
from app.web.render import render

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

_Id = Annotated[int | None, Query(ge=1, le=2**31 - 1)]


@router.get("/analyses/compare")
def compare_page(request: Request, user: PageUser, session: SessionDep,
                 a: _Id = None, b: _Id = None,
                 id: Annotated[list[int] | None, Query(max_length=10)] = None) -> Response:
    """``?a=..&b=..`` or two ``id`` (the ticked boxes of the patient page); the older
    analysis goes left (a), so differences read as "later minus earlier". Each analysis
    is read as on its own page (visibility, one ``analysis.compare`` audit row each)."""
    ids = [i for i in (a, b) if i is not None] + list(id or [])
    ids = list(dict.fromkeys(ids))
    if len(ids) != 2:
        raise InvalidInput(f"tick exactly two analyses to compare ({len(ids)} given)",
                           field="id")
    if not all(1 <= i <= 2**31 - 1 for i in ids):
        raise InvalidInput("an analysis id is out of range", field="id")
    first, second = sorted(
        (analyses_service.get_analysis_for_user(session, i, user) for i in ids),
        key=lambda x: (x.created_at, x.id))
    for x in (first, second):
        audit.record_access(session, user=user, action="analysis.compare",
                            entity="analysis", entity_id=x.id)
    patients = {}
    if user.may_see_patients:
        for x in (first, second):
            if x.patient_id is not None:
                patients[x.id] = session.get(Patient, x.patient_id)
    pa, pb = patients.get(first.id), patients.get(second.id)
    return render(request, "analysis_compare.html", {
        "a": first, "b": second, "pa": pa, "pb": pb,
        "same_patient": first.patient_id == second.patient_id,
        **hips_service.comparison(first, second)})
