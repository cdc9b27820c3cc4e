"""Editing a patient record: the personal fields, and the identifier (administrators
only); each change audited, stale edits refused.

The version of a record is its entity tag (:func:`etag`): a hash of the editable fields,
so that an edit made from an older reading of the record is refused
(:class:`PreconditionFailed`, 412) instead of silently overwriting what someone else
changed meanwhile.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

from pydantic import Field
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.models import Patient, User
from app.models.patient import identifier_key
from app.schemas.text import SafeText
from app.services import audit
from app.services.errors import Conflict, Forbidden, InvalidInput, PreconditionFailed
from app.services.patients import PatientData, get_patient_for_user

__all__ = ["EDITABLE", "PatientPatch", "etag", "if_match_ok", "snapshot", "update_patient"]

#: The fields an edit may change, in the order of the form.
EDITABLE = ("identifier", "name", "sex", "birth_date", "side", "notes")


class PatientPatch(PatientData):
    """The fields to change (the rules of :class:`PatientData`); a field left out stays
    as it is, ``null`` clears it (not the identifier)."""

    identifier: SafeText | None = Field(  # type: ignore[assignment]
        None, min_length=1, max_length=64,
        description="medical record number (unique; administrators only)",
        pattern=r"^[^\s\x00-\x1f][^\x00-\x1f]*$")


def snapshot(p: Patient) -> dict[str, Any]:
    """The editable fields of ``p`` as JSON values (dates as ISO text)."""
    return {"identifier": p.identifier, "name": p.name, "sex": p.sex,
            "birth_date": p.birth_date.isoformat() if p.birth_date else None,
            "side": p.side, "notes": p.notes}


def etag(p: Patient) -> str:
    """The record's entity tag (quoted, as the ``ETag`` header carries it)."""
    text = json.dumps([p.id, snapshot(p)], sort_keys=True, ensure_ascii=True)
    return '"' + hashlib.sha256(text.encode()).hexdigest()[:32] + '"'


def if_match_ok(header: str | None, current: str) -> bool:
    """Whether an ``If-Match`` header allows changing the record tagged ``current``
    (no header, ``*``, or a list naming it; a weak ``W/`` prefix is ignored)."""
    if header is None or header.strip() == "*":
        return True
    # The edit page carries the tag without its quotes (an HTML attribute), so quotes
    # are not part of the comparison.
    tags = [t.strip().removeprefix("W/").strip('"') for t in header.split(",")]
    return current.strip('"') in tags


def update_patient(session: Session, patient_id: int, patch: PatientPatch, *, user: User,
                   if_match: str | None = None, channel: str = "web") -> list[str]:
    """Apply the fields of ``patch`` that were sent (``model_fields_set``).

    Parameters
    ----------
    if_match : str, optional
        The ``ETag`` the client read (the ``If-Match`` header, or the version the edit
        page carries); without it the edit applies to the record as it is.

    Returns
    -------
    list of str
        The fields that changed (empty: nothing to store, nothing audited). Each is
        audited as ``patient.update.<field>``, without its values.

    Raises
    ------
    PreconditionFailed
        ``if_match`` is not the record's current tag (someone changed it meanwhile).
    Forbidden
        An identifier change by a non-administrator, or a role without patient access.
    Conflict
        The new identifier is another patient's (compared ignoring case and blanks), or
        the record is deleted.
    InvalidInput
        The identifier sent as null.
    NotFound
        The patient does not exist or is not visible.
    """
    p = get_patient_for_user(session, patient_id, user)
    # Row lock (PostgreSQL) from the version check to the commit: two edits of the same
    # version cannot both pass the check.
    session.refresh(p, with_for_update=True)
    if not if_match_ok(if_match, etag(p)):
        raise PreconditionFailed("the patient record was changed since you read it; read "
                                 "it again (its new ETag) and repeat your change")
    if p.is_deleted:
        raise Conflict("the patient record is deleted; restore it before editing")
    sent = {k: v for k, v in patch.model_dump().items() if k in patch.model_fields_set}
    if "identifier" in sent and sent["identifier"] is None:
        raise InvalidInput("identifier cannot be removed (it is required)",
                           field="identifier")
    changed = [f for f in EDITABLE if f in sent and sent[f] != getattr(p, f)]
    if not changed:
        return []
    if "identifier" in changed:
        _check_identifier(session, p, str(sent["identifier"]), user)
    for f in changed:
        setattr(p, f, sent[f])
    try:
        session.flush()
    except IntegrityError:  # the same MRN stored concurrently by another request
        session.rollback()
        raise Conflict("a patient with this identifier already exists") from None
    for f in changed:
        audit.record(session, user=user, action=f"patient.update.{f}", entity="patient",
                     entity_id=p.id, channel=channel)
    session.commit()
    return changed


def _check_identifier(session: Session, p: Patient, new: str, user: User) -> None:
    if not user.is_admin:
        raise Forbidden("only administrators may change a patient's identifier")
    other = session.scalar(select(Patient.id).where(
        Patient.identifier_key == identifier_key(new), Patient.id != p.id))
    if other is not None:
        raise Conflict("a patient with this identifier already exists (identifiers are "
                       "compared without case)")
