"""What an archive import keeps of a record's history (:mod:`app.services.archive`):
the same saved analysis is recognised when it comes again, and a file's patient block
must describe the stored patient it is filed under.

"The same file" is the same source analysis: its id in the installation that saved it,
its creation time there and its inputs (:func:`import_key`). The JSON and the CSV of one
analysis are therefore the same file; a hand-edited input makes another one.
"""

from __future__ import annotations

import hashlib
import json
import unicodedata
from datetime import UTC, date, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.models import Analysis, Patient, User
from app.models.patient import identifier_key
from app.services.errors import Conflict

__all__ = ["AlreadyImported", "PatientMismatch", "import_key", "find_imported",
           "check_same_patient", "same_identifier"]


class AlreadyImported(Conflict):
    """The file was imported for this patient before (→ 409); ``analysis_id`` is the
    analysis that import made."""

    def __init__(self, analysis_id: int) -> None:
        super().__init__(f"this file was already imported for this patient as analysis "
                         f"#{analysis_id} (/analyses/{analysis_id}); nothing was imported")
        self.analysis_id = analysis_id


class PatientMismatch(Conflict):
    """The file's patient block has the identifier of a stored patient but another name,
    sex or birth date (→ 409); ``fields`` names them (never their values)."""

    def __init__(self, fields: list[str]) -> None:
        names = ", ".join(f.replace("_", " ") for f in fields)
        super().__init__(f"the file's patient has this identifier but another {names} than "
                         "the stored patient record; nothing was imported (correct the "
                         "record in HIPSTRESS, or the file, first)")
        self.fields = fields


def import_key(source_id: int | None, created_at: datetime | None,
               inputs: dict[str, Any]) -> str:
    """SHA-256 (hex) of the source analysis id, its creation time (UTC) and its inputs
    (as the schema dumps them, so that ``200`` and ``200.0`` or a JSON and a CSV file
    agree)."""
    when = None
    if created_at is not None:
        aware = created_at if created_at.tzinfo else created_at.replace(tzinfo=UTC)
        when = aware.astimezone(UTC).isoformat()
    # Unset optional inputs (None) are left out: an input added in a later version,
    # absent from older files, does not make their file another one.
    given = {k: v for k, v in inputs.items() if v is not None}
    text = json.dumps({"id": source_id, "created_at": when, "inputs": given},
                      sort_keys=True, separators=(",", ":"), ensure_ascii=True)
    return hashlib.sha256(text.encode()).hexdigest()


def find_imported(session: Session, key: str, *, patient_id: int | None,
                  user: User) -> int | None:
    """Id of the analysis an earlier import of the same file made for this patient (for
    a file without patient: by this user, without patient), if any."""
    stmt = select(Analysis.id).where(Analysis.import_key == key)
    if patient_id is not None:
        stmt = stmt.where(Analysis.patient_id == patient_id)
    else:
        stmt = stmt.where(Analysis.patient_id.is_(None), Analysis.created_by == user.id)
    return session.scalar(stmt.order_by(Analysis.id).limit(1))


def same_identifier(a: str, b: str) -> bool:
    """Identifiers compared as their uniqueness is: ignoring case and surrounding blanks."""
    return identifier_key(a) == identifier_key(b)


def _name_key(name: str) -> str:
    # "Marija  Horvat" and "MARIJA HORVAT" name one person; "Marija Horvatova" does not.
    return " ".join(unicodedata.normalize("NFC", name).casefold().split())


def check_same_patient(p: Patient, *, name: str | None, sex: str | None,
                       birth_date: date | None) -> None:
    """Raise :class:`PatientMismatch` when the file's name, sex or birth date differ from
    the stored record's. A value missing on either side is no difference (as in the FHIR
    import; the import never changes the record)."""
    differ = []
    if name is not None and p.name is not None and _name_key(name) != _name_key(p.name):
        differ.append("name")
    if sex not in (None, "unknown") and p.sex not in (None, "unknown") and sex != p.sex:
        differ.append("sex")
    if birth_date is not None and p.birth_date is not None and birth_date != p.birth_date:
        differ.append("birth_date")
    if differ:
        raise PatientMismatch(differ)
