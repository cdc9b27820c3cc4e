"""The analysis service: validate → compute (``hipmodel``) → store → return.

Pages, API routes and CLI commands call these functions; none of them computes or writes
analyses themselves. Stored analyses are never changed: :func:`create_analysis` with
``previous_id`` records a corrected analysis linked to the one it replaces.

Visibility: an analysis of a patient is visible to administrators and clinicians (and
not, for clinicians, once the patient is deleted); an analysis without a patient is
visible to its author and to administrators.
"""

from __future__ import annotations

from functools import cache
from typing import Any, cast

from sqlalchemy import (
    ColumnElement,
    Executable,
    Select,
    Table,
    bindparam,
    exists,
    func,
    insert,
    not_,
    select,
)
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, make_transient_to_detached
from sqlalchemy.orm.instrumentation import manager_of_class

from app.models import Analysis, AuditEvent, Correction, Patient, User, utcnow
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
    "patients_of",
    "SORTS",
    "READING_RANK",
    "analysis_public",
    "history",
    "resolve_side",
    "current_version",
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


def resolve_side(given: str | None, *, patient: Patient | None = None,
                 previous: Analysis | None = None) -> str | None:
    """The side an analysis is stored with.

    The side given wins (both hips of one patient can be analysed, whatever the patient
    record says). Without one, a correction keeps its predecessor's side, and otherwise
    the patient's recorded side is taken where it names one hip (``left``/``right``);
    ``both`` is ambiguous and refused, no recorded side leaves it not recorded (None).

    Raises
    ------
    InvalidInput
        When no side is given and the patient's record names both hips.
    """
    if given is not None:
        return given
    if previous is not None and previous.side is not None:
        return previous.side
    recorded = patient.side if patient is not None else None
    if recorded in ("left", "right"):
        return recorded
    if recorded == "both":
        raise InvalidInput("side is required (left or right): the patient's record names "
                           "both hips", field="side")
    return None


def _already_corrected(previous_id: int, current: int | None) -> Conflict:
    return Conflict(f"analysis {previous_id} is already corrected by analysis {current}; "
                    f"correct analysis {current} instead (a history never forks)")


def create_analysis(session: Session, inputs: HipInputs, *, user: User,
                    patient_id: int | None = None, previous_id: int | None = None,
                    channel: str = "web", commit: bool = True) -> Analysis:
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
    commit : bool, default True
        False leaves the transaction open, so that an import of several records is
        stored all together or not at all (the caller commits or rolls back).

    Raises
    ------
    hipmodel.ModelDomainError
        When the pelvis is outside the reduction model (no force; nothing is stored). A
        hip beyond the contact-stress model is stored with an incomplete reading.
    NotFound, Forbidden, InvalidInput, Conflict
        For an invisible patient / previous analysis, a role without patient access,
        a previous analysis of another patient, a deleted patient (administrators), or a
        previous analysis that is already corrected (the message names the current one).
    """
    if previous_id is None and commit:
        stored = _insert_new(session, inputs, user, patient_id, channel)
        if stored is not None:
            return stored
    prev = None
    if previous_id is not None:
        prev = get_analysis_for_user(session, previous_id, user)
        if patient_id is None:
            patient_id = prev.patient_id
        elif prev.patient_id != patient_id:
            raise InvalidInput("previous_id refers to an analysis of another patient",
                               field="previous_id")
        if prev.superseded_by is not None:
            raise _already_corrected(previous_id, prev.superseded_by)
    patient = None
    if patient_id is not None:
        if not user.may_see_patients:
            raise Forbidden("your role does not give access to patient records")
        patient = _check_patient(session, patient_id, user)
    side = resolve_side(inputs.side, patient=patient, previous=prev)
    results = compute(inputs)
    a = Analysis(
        patient_id=patient_id,
        kind="hip",
        side=side,
        inputs=inputs.model_inputs(),
        results=results,
        model_version=str(results["model_version"]),
        created_by=user.id,
        previous_id=previous_id,
    )
    a.author = user
    session.add(a)
    session.flush()
    if previous_id is not None:
        # The primary key of analysis_corrections refuses a second correction made
        # concurrently (another thread or process) after the check above.
        session.add(Correction(previous_id=previous_id, analysis_id=a.id))
        try:
            session.flush()
        except IntegrityError:
            session.rollback()
            current = session.scalar(select(Correction.analysis_id).where(
                Correction.previous_id == previous_id))
            raise _already_corrected(previous_id, current) from None
    audit.record(session, user=user, action="analysis.create", entity="analysis",
                 entity_id=a.id, channel=channel)
    if commit:
        session.commit()
    return a


_ANALYSES = cast(Table, Analysis.__table__)
_AUDIT = cast(Table, AuditEvent.__table__)
#: Columns written by :func:`_insert_new`, each from the bound parameter of its name.
_COLUMNS = ("patient_id", "kind", "side", "inputs", "results", "model_version",
            "created_at", "created_by")
_AUDIT_COLUMNS = ("at", "user_id", "actor", "action", "entity", "entity_id", "channel")


@cache
def _insert_statement(with_patient: bool, with_audit: bool) -> Executable:
    """``INSERT INTO analyses ... SELECT <parameters> [WHERE <the patient is live>]
    RETURNING id`` and, with ``with_audit`` (PostgreSQL: DML in a ``WITH``), the audit row
    in the same statement: visibility check, insert and audit in one round trip.

    Built once per variant: its compiled form is cached by SQLAlchemy after the first use.
    """
    def value(c: str) -> Any:
        param = bindparam(c, type_=_ANALYSES.c[c].type)
        if c == "side" and with_patient:
            # no side given: the patient's recorded side where it names one hip
            recorded = select(Patient.side).where(
                Patient.id == bindparam("patient_id"),
                Patient.side.in_(("left", "right"))).scalar_subquery()
            return func.coalesce(param, recorded)
        return param

    values = select(*(value(c) for c in _COLUMNS))
    if with_patient:
        # ... and none stored for a record naming both hips (the caller says why)
        values = values.where(exists().where(
            Patient.id == bindparam("patient_id"), Patient.deleted_at.is_(None),
            func.coalesce(bindparam("side", type_=_ANALYSES.c.side.type), Patient.side,
                          "") != "both"))
    ins = insert(_ANALYSES).from_select(list(_COLUMNS), values).returning(
        _ANALYSES.c.id, _ANALYSES.c.side)
    if not with_audit:
        return ins
    new = ins.cte("new_analysis")
    audit_values = select(
        *(bindparam(c if c != "at" else "created_at",
                    type_=_AUDIT.c[c].type) for c in _AUDIT_COLUMNS[:-2]),
        new.c.id, bindparam("channel", type_=_AUDIT.c.channel.type))
    trail = insert(_AUDIT).from_select(list(_AUDIT_COLUMNS), audit_values).cte("trail")
    return select(new.c.id, new.c.side).add_cte(trail)


def _insert_new(session: Session, inputs: HipInputs, user: User, patient_id: int | None,
                channel: str) -> Analysis | None:
    """Store a new (not correcting) analysis with its audit row and commit; ``None``
    when ``patient_id`` is not a live patient, or no side is given for a patient whose
    record names both hips (nothing stored: the caller's checks then give the reason,
    NotFound, Conflict or InvalidInput). The side defaults as :func:`resolve_side` says,
    inside the INSERT.

    The patient's visibility is part of the INSERT (``WHERE EXISTS``), and the record is
    built from the values sent rather than read back, so the happy path is one
    statement (PostgreSQL) or two (SQLite, which has no DML in ``WITH``) and a commit.
    """
    if patient_id is not None and not user.may_see_patients:
        raise Forbidden("your role does not give access to patient records")
    try:
        results = compute(inputs)
    except Exception:
        if patient_id is not None:  # an unknown or deleted patient is said first
            _check_patient(session, patient_id, user)
        raise
    params: dict[str, Any] = {
        "patient_id": patient_id, "kind": "hip", "side": inputs.side,
        "inputs": inputs.model_inputs(),
        "results": results, "model_version": str(results["model_version"]),
        "created_at": utcnow(), "created_by": user.id,
    }
    pg = session.get_bind().dialect.name == "postgresql"
    if pg:
        params.update(user_id=user.id, actor=user.username, action="analysis.create",
                      entity="analysis", channel=channel)
    row = session.execute(_insert_statement(patient_id is not None, pg), params).first()
    if row is None:
        session.rollback()
        return None
    new_id, params["side"] = row
    if not pg:
        audit.record(session, user=user, action="analysis.create", entity="analysis",
                     entity_id=new_id, channel=channel, at=params["created_at"])
    # The record as a query would load it (as SQLAlchemy's loader does: a new instance
    # and its dict filled), without the attribute events of the constructor.
    a: Analysis = manager_of_class(Analysis).new_instance()
    a.__dict__.update({k: v for k, v in params.items() if k in _COLUMNS}, id=new_id,
                      previous_id=None, provenance=None, import_key=None,
                      superseded_in_source=False,
                      superseded_by=None,  # nothing corrects a new record yet
                      author=user)
    make_transient_to_detached(a)  # every column loaded, nothing pending
    session.add(a)  # before the commit: adding after it would begin a new transaction
    session.commit()
    return a


def _check_patient(session: Session, patient_id: int, user: User) -> Patient:
    patient = get_patient_for_user(session, patient_id, user)
    if patient.is_deleted:
        raise Conflict("the patient record is deleted; restore it before adding analyses")
    return patient


def _current() -> ColumnElement[bool]:
    # Current: nothing here corrects it, and it was not superseded in the archive it was
    # imported from (:attr:`Analysis.is_current` in SQL).
    return Analysis.superseded_by.is_(None) & not_(Analysis.superseded_in_source)


def _page(session: Session, stmt: Select[Analysis], limit: int, offset: int,
          current_only: bool, descending: bool = True) -> tuple[list[Analysis], int]:
    # Current analyses first (newest first), then the superseded ones.
    if current_only:
        stmt = stmt.where(_current())
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    order = (not_(_current()),
             Analysis.id.desc() if descending else Analysis.id.asc())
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


#: Sort orders of :func:`list_analyses_for_user`.
SORTS = ("date", "identifier", "reading")
#: Rank of a reading when sorting by it, most urgent highest: an incomplete reading
#: (a criterion not evaluated) needs a look first.
READING_RANK = {"normal": 0, "borderline": 1, "dysplastic": 2, "at_risk": 3, "incomplete": 4}


def list_analyses_for_user(session: Session, user: User, *, limit: int = 20,
                           offset: int = 0, current_only: bool = False,
                           sort: str = "date",
                           descending: bool = True) -> tuple[list[Analysis], int]:
    """Every analysis ``user`` may see, one page of it, and the total count.

    Parameters
    ----------
    sort : {"date", "identifier", "reading"}
        ``"date"``: current analyses first, then the superseded ones, each by date (as
        :func:`list_patient_analyses`). ``"identifier"``: by the patient's identifier
        (analyses without a patient last; only for users who may see patients, else by
        date). ``"reading"``: by the reading of the hip as it is shown
        (:data:`READING_RANK`). Ties go newest first.
    descending : bool
        Newest / last identifier / most urgent reading first.
    """
    if sort not in SORTS:
        raise InvalidInput(f"sort must be one of {', '.join(SORTS)}", field="sort")
    stmt = select(Analysis)
    if not user.is_admin:
        own_anonymous = (Analysis.patient_id.is_(None)) & (Analysis.created_by == user.id)
        if user.may_see_patients:
            live = select(Patient.id).where(Patient.deleted_at.is_(None))
            stmt = stmt.where(own_anonymous | Analysis.patient_id.in_(live))
        else:
            stmt = stmt.where(own_anonymous)
    if sort == "identifier" and user.may_see_patients:
        return _page_by_identifier(session, stmt, limit, offset, current_only, descending)
    if sort == "reading":
        return _page_by_reading(session, stmt, limit, offset, current_only, descending)
    return _page(session, stmt, limit, offset, current_only, descending)


def _page_by_identifier(session: Session, stmt: Select[Analysis], limit: int, offset: int,
                        current_only: bool,
                        descending: bool) -> tuple[list[Analysis], int]:
    if current_only:
        stmt = stmt.where(_current())
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    ident = Patient.identifier.desc() if descending else Patient.identifier.asc()
    # Without a patient there is no identifier: such analyses come last either way.
    stmt = (stmt.outerjoin(Patient, Patient.id == Analysis.patient_id)
            .order_by(Analysis.patient_id.is_(None), ident, Analysis.id.desc()))
    return list(session.scalars(stmt.limit(limit).offset(offset))), int(total)


def _page_by_reading(session: Session, stmt: Select[Analysis], limit: int, offset: int,
                     current_only: bool, descending: bool) -> tuple[list[Analysis], int]:
    # The reading shown may be re-derived from the stored numbers (older records), so it
    # is not a column: rank every visible analysis here, then load one page of them.
    if current_only:
        stmt = stmt.where(_current())
    ids = stmt.with_only_columns(Analysis.id, Analysis.inputs, Analysis.results)
    ranked = []
    for aid, inputs, results in session.execute(ids):
        reading = summary(current_results(inputs, results))["reading"]
        ranked.append((READING_RANK.get(reading, -1), aid))
    ranked.sort(key=lambda t: (-t[0] if descending else t[0], -t[1]))
    page = [aid for _, aid in ranked[offset:offset + limit]]
    found = {a.id: a for a in session.scalars(select(Analysis).where(Analysis.id.in_(page)))}
    return [found[i] for i in page if i in found], len(ranked)


def patients_of(session: Session, analyses: list[Analysis], user: User) -> dict[int, Patient]:
    """The patients of ``analyses`` by id, for showing their identifier and side (empty
    for users who may not see patient records)."""
    ids = {a.patient_id for a in analyses if a.patient_id is not None}
    if not ids or not user.may_see_patients:
        return {}
    return {p.id: p for p in session.scalars(select(Patient).where(Patient.id.in_(ids)))}


def current_version(session: Session, a: Analysis, user: User) -> Analysis | None:
    """The analysis of ``a``'s history that nothing corrects (``a`` itself while it is
    current); None when a later version is not visible to ``user``."""
    cur, seen = a, {a.id}
    while cur.superseded_by is not None and cur.superseded_by not in seen:
        try:
            cur = get_analysis_for_user(session, cur.superseded_by, user)
        except NotFound:
            return None
        seen.add(cur.id)
    return cur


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
    ``superseded_by`` (id of the analysis that corrects it, or None),
    ``superseded_in_source`` (imported from an archive where it was superseded), the
    inputs with the analysed ``side`` (None: not recorded), the results with
    the current reading, the ``summary`` of the patient's state and the ``provenance`` of
    an imported analysis (None otherwise)."""
    results = current_results(a.inputs, a.results)
    return {
        "id": a.id,
        "patient_id": a.patient_id,
        "previous_id": a.previous_id,
        "superseded_by": a.superseded_by,
        "superseded_in_source": bool(a.superseded_in_source),
        "created_at": a.created_at.isoformat(),
        "created_by": a.author.username if a.author is not None else None,
        "model_version": a.model_version,
        # the side is stored beside the model's inputs and given back among them
        "inputs": {**a.inputs, "side": a.side},
        "results": results,
        "summary": summary(results),
        "provenance": a.provenance,
    }
