"""Storing the good rows of a batch run as analyses (and patients) through the
services."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.services.batch.columns import MAX_STORE_ROWS, BatchFileError
from app.services.batch.rows import BatchRun
from app.services.batch.run import hip_inputs


@dataclass
class StoreSummary:
    """What :func:`store_rows` stored."""

    analyses: int = 0
    patients_created: int = 0
    without_patient: int = 0


def store_rows(session: Any, run: BatchRun, *, user: Any, channel: str = "web",
               progress: Callable[[int, int], None] | None = None) -> StoreSummary:
    """Store every good row as an analysis through the services (audited as usual).

    With a role that sees patient records, a row with an ``identifier`` becomes an
    analysis of that patient (created when missing); researchers, and rows without an
    identifier, get analyses without a patient (the identifier is then not stored).

    Raises
    ------
    BatchFileError
        When more than :data:`MAX_STORE_ROWS` rows would be stored (nothing stored).
    """
    from pydantic import ValidationError

    from app.services import analyses, patients
    from app.services.errors import DomainError
    from app.services.patients import PatientData

    good = [r for r in run.rows if r.ok]
    if len(good) > MAX_STORE_ROWS:
        raise BatchFileError(f"at most {MAX_STORE_ROWS:,} rows are stored per run; this "
                             f"file has {len(good):,} good rows")
    with_patient = bool(user.may_see_patients)
    if with_patient:  # check every identifier before the first record is written
        for r in good:
            if r.identifier:
                try:
                    PatientData.model_validate({"identifier": r.identifier})
                except ValidationError as exc:
                    raise BatchFileError(
                        f"row {r.row}: identifier {r.identifier[:70]!r} is not a valid "
                        f"medical record number ({exc.errors()[0]['msg']}); nothing stored"
                    ) from exc
    out = StoreSummary()
    for i, r in enumerate(good, start=1):
        patient_id = None
        try:
            if r.identifier and with_patient:
                p = patients.find_by_identifier(session, r.identifier, user)
                if p is None:
                    data = PatientData.model_validate({"identifier": r.identifier})
                    p = patients.create_patient(session, data, user=user, channel=channel)
                    out.patients_created += 1
                patient_id = p.id
            a = analyses.create_analysis(session, hip_inputs(r.inputs, r.side), user=user,
                                         patient_id=patient_id, channel=channel)
        except DomainError as exc:  # e.g. a deleted patient record: this row only
            session.rollback()
            r.note = f"not stored: {exc.message}"
            continue
        r.analysis_id, r.patient_id = a.id, patient_id
        out.analyses += 1
        out.without_patient += patient_id is None
        if progress is not None and (i % 100 == 0 or i == len(good)):
            progress(i, len(good))
    run.stored = True
    return out
