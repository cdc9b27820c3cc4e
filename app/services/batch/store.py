"""Storing the good rows of a batch run as analyses (and patients) through the
services: resumable and free of duplicates.

A run is the file's SHA-256 and the user (table ``batch_runs``); every stored row is
recorded in ``batch_run_rows`` (primary key: run and row number) in the transaction that
stores its analysis. Rows are stored in transactions of :data:`CHUNK_ROWS`, each
reported as it commits; after a crash a rerun of the same file stores only the rows no
transaction committed, and a concurrent second copy of a row fails on the primary key.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from app.services.batch.columns import MAX_STORE_ROWS, BatchFileError
from app.services.batch.rows import BatchRow, BatchRun
from app.services.batch.run import hip_inputs

__all__ = ["CHUNK_ROWS", "StoreSummary", "file_digest", "store_rows"]

_log = logging.getLogger("hipstress.batch")

#: Rows stored per transaction (a crash loses at most this many rows' work, never data).
CHUNK_ROWS = 500


@dataclass
class StoreSummary:
    """What :func:`store_rows` stored.

    Attributes
    ----------
    run_id : int
        The run (``batch_runs.id``) the rows are recorded under.
    analyses : int
        Analyses stored by this call.
    already : int
        Rows stored by an earlier call for the same file and user (not stored again).
    patients_created, without_patient : int
        Of this call's analyses.
    transactions : int
        Transactions committed by this call.
    """

    run_id: int = 0
    analyses: int = 0
    already: int = 0
    patients_created: int = 0
    without_patient: int = 0
    transactions: int = 0


def file_digest(data: bytes) -> str:
    """The SHA-256 of a batch file (hex), which names its run with the user."""
    return hashlib.sha256(data).hexdigest()


def _check_identifiers(good: list[BatchRow]) -> None:
    """Every identifier a valid MRN, before the first record is written."""
    from pydantic import ValidationError

    from app.services.patients import PatientData

    for r in good:
        if r.identifier:
            try:
                PatientData.model_validate({"identifier": r.identifier})
            except ValidationError as exc:
                raise BatchFileError(
                    f"row {r.row}: identifier {r.identifier[:70]!r} is not a valid "
                    f"medical record number ({exc.errors()[0]['msg']}); nothing stored"
                ) from exc


def _run_record(session: Any, user: Any, digest: str, name: str, channel: str,
                n_good: int) -> Any:
    """The run of this file and user, created (and committed) when new."""
    from sqlalchemy import select
    from sqlalchemy.exc import IntegrityError

    from app.models import BatchRun as RunRecord

    def find() -> Any:
        return session.scalar(select(RunRecord).where(
            RunRecord.user_id == user.id, RunRecord.file_sha256 == digest))

    found = find()
    if found is not None:
        return found
    record = RunRecord(user_id=user.id, file_sha256=digest, file_name=name[:255],
                       channel=channel, rows_good=n_good, rows_stored=0)
    session.add(record)
    try:
        session.commit()
    except IntegrityError:  # the same file started at the same moment elsewhere
        session.rollback()
        return find()
    return record


def _stored_rows(session: Any, run_id: int) -> dict[int, tuple[int, int | None]]:
    """Row number → (analysis id, patient id) of the rows the run has stored."""
    from sqlalchemy import select

    from app.models import Analysis, BatchRunRow

    q = (select(BatchRunRow.row, Analysis.id, Analysis.patient_id)
         .join(Analysis, Analysis.id == BatchRunRow.analysis_id)
         .where(BatchRunRow.run_id == run_id))
    return {row: (aid, pid) for row, aid, pid in session.execute(q)}


def _store_one(session: Any, r: BatchRow, user: Any, channel: str,
               with_patient: bool) -> tuple[int, int | None, bool]:
    """Analysis (and patient) of one row in the open transaction: (analysis id,
    patient id, patient created)."""
    from app.services import analyses, patients
    from app.services.patients import PatientData

    patient_id, created = None, False
    if r.identifier and with_patient:
        p = patients.find_by_identifier(session, r.identifier, user)
        if p is None:
            data = PatientData.model_validate({"identifier": r.identifier})
            p = patients.create_patient(session, data, user=user, channel=channel,
                                        commit=False)
            created = True
        patient_id = p.id
    a = analyses.create_analysis(session, hip_inputs(r.inputs, r.side), user=user,
                                 patient_id=patient_id, channel=channel, commit=False)
    return a.id, patient_id, created


def _store_chunk(session: Any, chunk: list[BatchRow], run_id: int, user: Any,
                 channel: str, with_patient: bool, out: StoreSummary) -> bool:
    """Store ``chunk`` in one transaction; False when another process stored some of
    its rows first (nothing of the chunk stored: the caller reloads what is stored)."""
    from sqlalchemy import update
    from sqlalchemy.exc import IntegrityError

    from app.models import BatchRun as RunRecord
    from app.models import BatchRunRow
    from app.services.errors import DomainError

    failed: set[int] = set()
    retries = 0
    while True:
        done: list[tuple[BatchRow, int, int | None, bool]] = []
        restart = False
        for r in chunk:
            if r.row in failed:
                continue
            try:
                done.append((r, *_store_one(session, r, user, channel, with_patient)))
            except DomainError as exc:  # e.g. a deleted patient record: this row only
                if not session.in_transaction() and retries < 3:
                    # the service rolled the chunk back (a patient created concurrently):
                    # the chunk again, which now finds that patient
                    retries += 1
                    restart = True
                    break
                failed.add(r.row)
                r.note = f"not stored: {exc.message}"
                if not session.in_transaction():
                    restart = True
                    break
        if not restart:
            break
    for r, aid, _, _ in done:
        session.add(BatchRunRow(run_id=run_id, row=r.row, analysis_id=aid))
    session.execute(update(RunRecord).where(RunRecord.id == run_id).values(
        rows_stored=RunRecord.rows_stored + len(done)))
    try:
        session.commit()
    except IntegrityError:  # a concurrent rerun committed some of these rows
        session.rollback()
        return False
    for r, aid, pid, created in done:
        r.analysis_id, r.patient_id = aid, pid
        out.patients_created += created
        out.without_patient += pid is None
    out.analyses += len(done)
    out.transactions += 1
    return True


def store_rows(session: Any, run: BatchRun, *, user: Any, digest: str, file_name: str,
               channel: str = "web", chunk_rows: int = CHUNK_ROWS,
               progress: Callable[[int, int], None] | None = None) -> StoreSummary:
    """Store every good row not yet stored for this file and user as an analysis
    through the services (audited as usual), in transactions of ``chunk_rows`` rows.

    With a role that sees patient records, a row with an ``identifier`` becomes an
    analysis of that patient (created when missing); researchers, and rows without an
    identifier, get analyses without a patient (the identifier is then not stored).
    Rows an earlier call stored for the same file (``digest``) and user get the ids of
    that call and are not stored again.

    Parameters
    ----------
    digest : str
        :func:`file_digest` of the file's bytes.
    file_name : str
        Shown with the run.
    progress : callable, optional
        Called as ``progress(rows_stored, rows_good)`` after each committed transaction
        (the rows stored by earlier calls included).

    Raises
    ------
    BatchFileError
        When more than :data:`MAX_STORE_ROWS` rows would be stored, or an identifier is
        not a valid medical record number (nothing stored).
    """
    good = [r for r in run.rows if r.ok]
    if len(good) > MAX_STORE_ROWS:
        raise BatchFileError(f"at most {MAX_STORE_ROWS:,} rows are stored per run; this "
                             f"file has {len(good):,} good rows")
    with_patient = bool(user.may_see_patients)
    if with_patient:
        _check_identifiers(good)
    record = _run_record(session, user, digest, file_name, channel, len(good))
    out = StoreSummary(run_id=record.id)
    stored = _stored_rows(session, record.id)
    session.commit()  # no transaction held open between the chunks' reads
    out.already = sum(r.row in stored for r in good)
    todo = [r for r in good if r.row not in stored]
    if progress is not None:
        progress(out.already, len(good))
    while todo:
        chunk, todo = todo[:chunk_rows], todo[chunk_rows:]
        if not _store_chunk(session, chunk, record.id, user, channel, with_patient, out):
            stored = _stored_rows(session, record.id)  # what the other process stored
            session.commit()
            taken = [r for r in chunk if r.row in stored]
            if not taken:
                raise RuntimeError("a batch chunk failed on a constraint other than its "
                                   "rows'")  # not a race: never loop
            out.already += len(taken)
            todo = [r for r in chunk if r.row not in stored] + todo
            continue
        done = out.already + out.analyses
        # counts and ids only: the server log says how far a run got when it commits
        _log.info("batch rows stored", extra={"run_id": record.id, "stored": done,
                                              "of": len(good)})
        if progress is not None:
            progress(done, len(good))
    stored = _stored_rows(session, record.id)
    for r in good:
        if r.analysis_id is None and r.row in stored:
            r.analysis_id, r.patient_id = stored[r.row]
    _finish(session, record.id)
    run.stored = True
    return out


def _finish(session: Any, run_id: int) -> None:
    from sqlalchemy import update

    from app.models import BatchRun as RunRecord
    from app.models import utcnow

    session.execute(update(RunRecord).where(RunRecord.id == run_id).values(
        finished_at=utcnow()))
    session.commit()
