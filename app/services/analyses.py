"""The analysis service: validate → compute (``hipmodel``) → store → return.

Pages, API routes and CLI commands call these functions; none of them computes or writes
analyses themselves. Stored analyses are never changed: :func:`create_analysis` with
``previous_id`` records a corrected analysis linked to the one it replaces.

Visibility: an analysis of a patient is visible to administrators and clinicians (and
not, for clinicians, once the patient is deleted); an analysis without a patient is
visible to its author and to administrators.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import Select, func, select
from sqlalchemy.orm import Session

from app.models import Analysis, Patient, User
from app.schemas.inputs import HipInputs
from app.services import audit
from app.services.compute import compute
from app.services.errors import Conflict, Forbidden, InvalidInput, NotFound
from app.services.patients import get_patient_for_user
from app.services.readings import current_results, summary

__all__ = [
    "compute_only",
    "create_analysis",
    "get_analysis_for_user",
    "list_patient_analyses",
    "list_analyses_for_user",
    "analysis_public",
    "history",
]


def compute_only(inputs: HipInputs) -> dict[str, Any]:
    """Results of the JSON contract; nothing stored (raises ``ModelDomainError``)."""
    return compute(inputs)


def _visible(session: Session, a: Analysis, user: User) -> bool:
    if a.patient_id is None:
        return user.is_admin or a.created_by == user.id
    if not user.may_see_patients:
        return False
    if user.is_admin:
        return True
    deleted = session.scalar(select(Patient.deleted_at).where(Patient.id == a.patient_id))
    return deleted is None


def get_analysis_for_user(session: Session, analysis_id: int, user: User) -> Analysis:
    """The stored analysis ``analysis_id`` if ``user`` may see it.

    Raises
    ------
    NotFound
        When it does not exist or is not visible to ``user`` (indistinguishable on
        purpose, so ids of other people's records leak nothing).
    """
    a = session.get(Analysis, analysis_id)
    if a is None or not _visible(session, a, user):
        raise NotFound("analysis not found")
    return a


def create_analysis(session: Session, inputs: HipInputs, *, user: User,
                    patient_id: int | None = None, previous_id: int | None = None,
                    channel: str = "web") -> Analysis:
    """Compute and store an analysis.

    Parameters
    ----------
    inputs : HipInputs
        Validated radiograph measurements in the clinician's units.
    patient_id : int, optional
        Patient the analysis belongs to (must be visible to ``user``).
    previous_id : int, optional
        Analysis this one corrects; it must be visible and of the same patient (the patient
        is taken from it when ``patient_id`` is not given).

    Raises
    ------
    hipmodel.ModelDomainError
        When the hip is outside the model's validity (nothing is stored).
    NotFound, Forbidden, InvalidInput, Conflict
        For an invisible patient / previous analysis, a role without patient access,
        a previous analysis of another patient, or a deleted patient (administrators).
    """
    if previous_id is not None:
        prev = get_analysis_for_user(session, previous_id, user)
        if patient_id is None:
            patient_id = prev.patient_id
        elif prev.patient_id != patient_id:
            raise InvalidInput("previous_id refers to an analysis of another patient",
                               field="previous_id")
    if patient_id is not None:
        if not user.may_see_patients:
            raise Forbidden("your role does not give access to patient records")
        if get_patient_for_user(session, patient_id, user).is_deleted:
            raise Conflict("the patient record is deleted; restore it before adding analyses")
    results = compute(inputs)
    a = Analysis(
        patient_id=patient_id,
        kind="hip",
        inputs=inputs.model_dump(mode="json"),
        results=results,
        model_version=str(results["model_version"]),
        created_by=user.id,
        previous_id=previous_id,
    )
    a.author = user
    session.add(a)
    session.flush()
    audit.record(session, user=user, action="analysis.create", entity="analysis",
                 entity_id=a.id, channel=channel)
    session.commit()
    return a


def _page(session: Session, stmt: Select[Analysis], limit: int, offset: int,
          current_only: bool) -> tuple[list[Analysis], int]:
    # Current analyses first (newest first), then the superseded ones.
    if current_only:
        stmt = stmt.where(Analysis.superseded_by.is_(None))
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    order = (Analysis.superseded_by.is_not(None), Analysis.id.desc())
    rows = session.scalars(stmt.order_by(*order).limit(limit).offset(offset))
    return list(rows), int(total)


def list_patient_analyses(session: Session, patient_id: int, user: User, *,
                          limit: int = 100, offset: int = 0,
                          current_only: bool = False) -> tuple[list[Analysis], int]:
    """Analyses of a visible patient, current ones first (newest first), then the
    superseded ones, and their total count; ``current_only`` leaves the superseded out."""
    get_patient_for_user(session, patient_id, user)
    stmt = select(Analysis).where(Analysis.patient_id == patient_id)
    return _page(session, stmt, limit, offset, current_only)


def list_analyses_for_user(session: Session, user: User, *, limit: int = 20,
                           offset: int = 0,
                           current_only: bool = False) -> tuple[list[Analysis], int]:
    """Every analysis ``user`` may see, ordered as :func:`list_patient_analyses`, and the
    total count."""
    stmt = select(Analysis)
    if not user.is_admin:
        own_anonymous = (Analysis.patient_id.is_(None)) & (Analysis.created_by == user.id)
        if user.may_see_patients:
            live = select(Patient.id).where(Patient.deleted_at.is_(None))
            stmt = stmt.where(own_anonymous | Analysis.patient_id.in_(live))
        else:
            stmt = stmt.where(own_anonymous)
    return _page(session, stmt, limit, offset, current_only)


def history(session: Session, a: Analysis, user: User) -> list[Analysis]:
    """The chain of earlier versions of ``a`` (newest first) that ``user`` may see."""
    out: list[Analysis] = []
    seen = {a.id}
    cur = a
    while cur.previous_id is not None and cur.previous_id not in seen:
        try:
            cur = get_analysis_for_user(session, cur.previous_id, user)
        except NotFound:
            break
        seen.add(cur.id)
        out.append(cur)
    return out


def analysis_public(a: Analysis) -> dict[str, Any]:
    """The stored analysis as the API returns it and ``export.json`` saves it: the record,
    ``superseded_by`` (id of the analysis that corrects it, or None), the results with
    the current reading and the ``summary`` of the patient's state."""
    results = current_results(a.inputs, a.results)
    return {
        "id": a.id,
        "patient_id": a.patient_id,
        "previous_id": a.previous_id,
        "superseded_by": a.superseded_by,
        "created_at": a.created_at.isoformat(),
        "created_by": a.author.username if a.author is not None else None,
        "model_version": a.model_version,
        "inputs": a.inputs,
        "results": results,
        "summary": summary(results),
    }
