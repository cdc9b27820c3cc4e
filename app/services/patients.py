"""Patient records: create, search, read, soft delete (and restore, for administrators).

Researchers never see patient records; non-administrators never see deleted ones.
"""

from __future__ import annotations

from datetime import date
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator
from sqlalchemy import func, or_, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.core.text import search_key
from app.models import Patient, User, utcnow
from app.models.patient import identifier_key
from app.schemas.text import MultilineText, SafeText
from app.services import audit
from app.services.errors import Conflict, Forbidden, NotFound

__all__ = [
    "PatientData",
    "create_patient",
    "get_patient_for_user",
    "search_patients",
    "delete_patient",
    "restore_patient",
    "find_by_identifier",
    "require_patient_access",
]


class PatientData(BaseModel):
    """Personal data of a patient; only the identifier (MRN) is required."""

    model_config = ConfigDict(extra="forbid", str_strip_whitespace=True)

    identifier: SafeText = Field(min_length=1, max_length=64,
                            description="medical record number (unique)",
                            pattern=r"^[^\s\x00-\x1f][^\x00-\x1f]*$")
    name: SafeText | None = Field(None, max_length=200)
    sex: Literal["female", "male", "other", "unknown"] | None = None
    birth_date: date | None = Field(None, description="ISO date, YYYY-MM-DD")
    side: Literal["left", "right", "both"] | None = Field(
        None, description="hip(s) of interest: the default side of a new analysis when "
                          "it names one hip (each analysis stores its own side)")
    notes: MultilineText | None = Field(None, max_length=5000)

    @field_validator("name", "notes", mode="before")
    @classmethod
    def _blank_is_none(cls, v: object) -> object:
        return None if isinstance(v, str) and not v.strip() else v

    @field_validator("birth_date")
    @classmethod
    def _not_future(cls, v: date | None) -> date | None:
        if v is not None and not (date(1890, 1, 1) <= v <= date.today()):
            raise ValueError("birth_date must lie between 1890-01-01 and today")
        return v


def require_patient_access(user: User) -> None:
    """Raise :class:`Forbidden` for users who may not see patient records."""
    if not user.may_see_patients:
        raise Forbidden("your role does not give access to patient records")


def find_by_identifier(session: Session, identifier: str, user: User) -> Patient | None:
    """The visible patient with this MRN, if any."""
    require_patient_access(user)
    p = session.scalar(select(Patient).where(
        Patient.identifier_key == identifier_key(identifier)))
    if p is None or (p.is_deleted and not user.is_admin):
        return None
    return p


def create_patient(session: Session, data: PatientData, *, user: User,
                   channel: str = "web", commit: bool = True,
                   savepoint: bool = False) -> Patient:
    """Store a new patient (raises :class:`Conflict` on a duplicate MRN); ``commit=False``
    leaves the transaction open for an import that stores several records at once, and
    ``savepoint`` inserts under a SAVEPOINT, so that a duplicate found only by the
    database (a concurrent insert) leaves the caller's transaction usable."""
    require_patient_access(user)
    # Unique after trimming and case-folding: "case-a" and "CASE-A" are one patient.
    if session.scalar(select(Patient.id).where(
            Patient.identifier_key == identifier_key(data.identifier))):
        raise Conflict("a patient with this identifier already exists (identifiers are "
                       "compared without case)")
    p = Patient(**data.model_dump(), created_by=user.id)
    try:
        if savepoint:  # a lost race undoes this insert only, not the caller's transaction
            with session.begin_nested():
                session.add(p)
                session.flush()
        else:
            session.add(p)
            session.flush()
    except IntegrityError as exc:  # concurrent insert of the same MRN
        if not savepoint:
            session.rollback()
        raise Conflict("a patient with this identifier already exists") from exc
    audit.record(session, user=user, action="patient.create", entity="patient", entity_id=p.id,
                 channel=channel)
    if commit:
        session.commit()
    return p


def get_patient_for_user(session: Session, patient_id: int, user: User) -> Patient:
    """The patient if it exists and ``user`` may see it, else :class:`NotFound`."""
    require_patient_access(user)
    p = session.get(Patient, patient_id)
    if p is None or (p.is_deleted and not user.is_admin):
        raise NotFound("patient not found")
    return p


def _like_escape(text: str) -> str:
    """``text`` as a literal inside a LIKE pattern (``%``, ``_`` and ``\\`` escaped)."""
    return text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")


def search_patients(session: Session, user: User, *, query: str | None = None,
                    limit: int = 20, offset: int = 0,
                    include_deleted: bool = False) -> tuple[list[Patient], int]:
    """Patients matching ``query``, newest first, with the total count for pagination.

    A patient matches when ``query`` is part of the identifier (case-insensitive) or of
    the name, where accents and case do not matter either ("ziga" finds "Žiga Šimenc",
    through the normalised column ``name_search``).
    """
    require_patient_access(user)
    stmt = select(Patient)
    if not (include_deleted and user.is_admin):
        stmt = stmt.where(Patient.deleted_at.is_(None))
    q = (query or "").strip()
    if q:
        stmt = stmt.where(or_(
            func.lower(Patient.identifier).like(f"%{_like_escape(q.lower())}%", escape="\\"),
            Patient.name_search.like(f"%{_like_escape(search_key(q) or '')}%", escape="\\"),
        ))
    total = session.scalar(select(func.count()).select_from(stmt.subquery())) or 0
    rows = session.scalars(stmt.order_by(Patient.id.desc()).limit(limit).offset(offset))
    return list(rows), int(total)


def delete_patient(session: Session, patient_id: int, *, user: User,
                   channel: str = "web") -> Patient:
    """Soft delete: the record stays (with its analyses) and administrators still see it."""
    p = get_patient_for_user(session, patient_id, user)
    if not p.is_deleted:
        p.deleted_at = utcnow()
        p.deleted_by = user.id
        audit.record(session, user=user, action="patient.delete", entity="patient",
                     entity_id=p.id, channel=channel)
        session.commit()
    return p


def restore_patient(session: Session, patient_id: int, *, user: User,
                    channel: str = "web") -> Patient:
    """Undo a soft delete (administrators only)."""
    if not user.is_admin:
        raise Forbidden("only administrators may restore deleted patients")
    p = get_patient_for_user(session, patient_id, user)
    if p.is_deleted:
        p.deleted_at = None
        p.deleted_by = None
        audit.record(session, user=user, action="patient.restore", entity="patient",
                     entity_id=p.id, channel=channel)
        session.commit()
    return p
