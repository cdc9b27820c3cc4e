"""Archive files: a saved analysis (the JSON or CSV of "Save JSON" / "Save CSV") or a
whole patient exported as one JSON file, and both imported again.

An import never stores the file's results: it validates the file's inputs, computes them
with the current model through :func:`app.services.analyses.create_analysis` and records
in ``Analysis.provenance`` the original id, date and model version together with the
quantities whose recomputed value differs from the file's (beyond :data:`REL_TOL`).
Everything one file brings in (patient, analyses, audit events) is stored in one
transaction: a file that is rejected changes nothing.

Formats
-------
Saved analysis (``format`` ``hipstress.analysis/1``)
    The record of :func:`app.services.analyses.analysis_public` plus ``format`` and, when
    the analysis has a patient and the user may see patients, ``patient`` (the personal
    fields, :class:`app.services.patients.PatientData`). The CSV holds the same keys,
    dotted (``inputs.l_mm``, ``patient.identifier``), in rows ``quantity,value,unit``.
    Files saved before the ``format`` key existed are accepted too.
Patient file (``format`` ``hipstress.patient/1``)
    ``{format, exported_at, patient, analyses: [saved analyses, oldest first]}``; the
    correction links (``previous_id``) refer to ids within the file and are remapped to
    the new ids on import.
"""

from __future__ import annotations

import csv
import io
import json
from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app.core.csvsafe import csv_uncell
from app.core.jsonbody import JsonTooDeep, loads_bounded
from app.models import Analysis, Patient, User, utcnow
from app.schemas.inputs import HipInputs
from app.schemas.text import SafeText, json_text_problem
from app.services import audit
from app.services.analyses import analysis_public, create_analysis
from app.services.archive_diff import ABS_TOL, REL_TOL, differences, finite, quoted
from app.services.archive_history import (
    AlreadyImported,
    check_same_patient,
    find_imported,
    import_key,
    same_identifier,
)
from app.services.errors import DomainError, Forbidden, InvalidInput
from app.services.patients import (
    PatientData,
    create_patient,
    find_by_identifier,
    get_patient_for_user,
)
from hipmodel.validation import ModelDomainError

__all__ = [
    "FORMAT_ANALYSIS",
    "FORMAT_PATIENT",
    "MAX_FILE_BYTES",
    "REL_TOL",
    "ABS_TOL",
    "FileRejected",
    "FileTooLarge",
    "SavedAnalysis",
    "SavedPatientFile",
    "saved_analysis",
    "patient_file",
    "parse_analysis_file",
    "parse_patient_file",
    "differences",
    "import_analysis",
    "import_patient",
]

FORMAT_ANALYSIS = "hipstress.analysis/1"
FORMAT_PATIENT = "hipstress.patient/1"
#: Largest file accepted (a patient with a few hundred analyses fits easily).
MAX_FILE_BYTES = 2 * 1024 * 1024
_MAX_LISTED = 200  # differences kept per analysis (a foreign file could have thousands)
_MAX_QUOTED = 200  # characters of an offending input quoted in an error
_MAX_DEPTH = 32  # nesting of a file's results (ours is 5 deep)
_MAX_ANALYSES = 2000


class FileRejected(InvalidInput):
    """A file that is not a valid HIPSTRESS archive file (→ 422). ``errors`` lists what
    is wrong in the shape of the API's validation errors: ``{loc, msg, type}``."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        super().__init__("; ".join(_describe(e) for e in errors) or "invalid file")
        self.errors = errors


class FileTooLarge(DomainError):
    """A file above :data:`MAX_FILE_BYTES` (→ 413)."""

    status_code = 413

    def __init__(self) -> None:
        super().__init__(f"the file is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB")


def _describe(e: dict[str, Any]) -> str:
    where = ".".join(str(x) for x in e["loc"] if x != "body")
    return f"{where}: {e['msg']}" if where else str(e["msg"])


def _reject(loc: list[str | int], msg: str, typ: str) -> FileRejected:
    return FileRejected([{"loc": ["body", *loc], "msg": msg, "type": typ}])


# --- file shapes ---------------------------------------------------------------------

class SavedPatient(PatientData):
    """The ``patient`` block of a file (fields of a newer version are ignored)."""

    model_config = ConfigDict(extra="ignore")

    @field_validator("name", "notes")
    @classmethod
    def _no_nul(cls, v: str | None) -> str | None:
        # PostgreSQL text cannot hold NUL; refuse it here rather than fail on storing.
        if v is not None and "\x00" in v:
            raise ValueError("must not contain NUL characters")
        return v


class SavedAnalysis(BaseModel):
    """One saved analysis as the import reads it (other keys, e.g. ``summary``, are
    derived and ignored)."""

    model_config = ConfigDict(extra="ignore")

    format: str | None = None
    id: int | None = Field(None, ge=1, le=2**63 - 1)
    previous_id: int | None = Field(None, ge=1, le=2**63 - 1)
    superseded_by: int | None = Field(None, ge=1, le=2**63 - 1)
    superseded_in_source: bool = False
    created_at: datetime | None = None
    created_by: SafeText | None = Field(None, max_length=200)
    model_version: SafeText = Field(min_length=1, max_length=64)
    inputs: HipInputs
    results: dict[str, Any]
    patient: SavedPatient | None = None

    @field_validator("format")
    @classmethod
    def _ours(cls, v: str | None) -> str | None:
        if v == FORMAT_PATIENT:
            raise ValueError("this is a whole-patient file: import it with "
                             "POST /api/v1/patients/import")
        if v is not None and v != FORMAT_ANALYSIS:
            raise ValueError(f"not a HIPSTRESS analysis file (format {FORMAT_ANALYSIS} "
                             "expected)")
        return v


class SavedPatientFile(BaseModel):
    """A whole patient: the record and every analysis."""

    model_config = ConfigDict(extra="ignore")

    format: Literal["hipstress.patient/1"] = Field(
        description=f"always {FORMAT_PATIENT}")
    patient: SavedPatient
    analyses: list[SavedAnalysis] = Field(max_length=_MAX_ANALYSES)


def _validation_errors(exc: ValidationError, prefix: list[str | int]) -> FileRejected:
    errors = []
    for e in exc.errors():
        item: dict[str, Any] = {
            "loc": ["body", *prefix, *e["loc"]],
            "msg": str(e["msg"]).removeprefix("Value error, "),
            "type": str(e["type"]),
        }
        inp = e.get("input")
        if isinstance(inp, int | float | bool) or isinstance(inp, str) and len(inp) <= _MAX_QUOTED:
            item["input"] = quoted(inp)
        errors.append(item)
    return FileRejected(errors)


# --- reading files -------------------------------------------------------------------

def _text(data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise _reject([], "the file is not UTF-8 text (a HIPSTRESS JSON or CSV file "
                          "expected)", "unicode_decode") from None


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number JSON allows")


def _load_json(data: bytes) -> Any:
    text = _text(data)
    try:
        return loads_bounded(text, parse_float=finite, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise _reject([], f"the file is not valid JSON (truncated or damaged?): {exc.msg} "
                          f"at line {exc.lineno}, column {exc.colno}", "json_invalid") from None
    except JsonTooDeep as exc:
        raise _reject([], f"the file is {exc}", "json_invalid") from None
    except ValueError as exc:  # NaN, Infinity, 1e999, an integer of 5000 digits
        raise _reject([], f"the file is not valid JSON: {exc}", "json_invalid") from None


def _load_csv(data: bytes) -> dict[str, Any]:
    """Rows ``quantity,value,unit`` → the nested record (values stay text; ``""`` is
    null), the inverse of :func:`app.services.exports.flatten`."""
    text = _text(data)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise _reject([], f"the file is not valid CSV: {exc}", "csv_invalid") from None
    if not rows or [c.strip() for c in rows[0]] != ["quantity", "value", "unit"]:
        raise _reject([], "not a HIPSTRESS CSV file: the first row must be "
                          "quantity,value,unit", "csv_header")
    root: dict[str, Any] = {}
    for n, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) not in (2, 3) or not row[0]:
            raise _reject([f"row {n}"], "expected three columns quantity,value,unit",
                          "csv_row")
        *parents, leaf = row[0].split(".")
        node = root
        for part in parents:
            child = node.setdefault(part, {})
            if not isinstance(child, dict):
                raise _reject([f"row {n}"], f"{row[0]} clashes with an earlier row",
                              "csv_row")
            node = child
        if leaf in node:
            raise _reject([f"row {n}"], f"{row[0]} is given twice", "csv_row")
        node[leaf] = csv_uncell(row[1]) if row[1] != "" else None
    if isinstance(root.get("inputs"), dict):
        root["inputs"] = _numbers(root["inputs"])
    return root


def _numbers(node: dict[str, Any]) -> dict[str, Any]:
    # CSV cells are text; the inputs are strict JSON numbers, so a cell that reads as a
    # finite number becomes one (anything else stays text and is refused by the schema,
    # naming the field, its unit and range).
    out: dict[str, Any] = {}
    for k, v in node.items():
        if isinstance(v, dict):
            out[k] = _numbers(v)
            continue
        try:
            out[k] = finite(v) if isinstance(v, str) else v
        except ValueError:
            out[k] = v
    return out


def _sniff(data: bytes) -> str:
    head = data[:64].lstrip(b"\xef\xbb\xbf \t\r\n")
    if head.startswith((b"{", b"[")):
        return "json"
    if head.lower().startswith(b"quantity"):
        return "csv"
    return "json"  # reported as "not valid JSON", the more common of the two


def parse_analysis_file(data: bytes, kind: str | None = None) -> tuple[SavedAnalysis, str]:
    """A saved analysis file → its validated content and its kind (``json``/``csv``).

    Parameters
    ----------
    data : bytes
        The file as uploaded (at most :data:`MAX_FILE_BYTES`).
    kind : {"json", "csv"}, optional
        From the upload's content type; guessed from the first bytes when not given.

    Raises
    ------
    FileRejected
        Truncated or damaged JSON, a CSV of something else, a wrong schema or an input
        outside its range (the message names the field, its unit and the range).
    FileTooLarge
        Above :data:`MAX_FILE_BYTES`.
    """
    if len(data) > MAX_FILE_BYTES:
        raise FileTooLarge()
    kind = kind or _sniff(data)
    raw = _load_csv(data) if kind == "csv" else _load_json(data)
    if not isinstance(raw, dict):
        raise _reject([], "not a HIPSTRESS analysis file (a JSON object expected)",
                      "model_type")
    try:
        saved = SavedAnalysis.model_validate(raw)
    except ValidationError as exc:
        raise _validation_errors(exc, []) from None
    _check_depth(saved.results, ["results"])
    _check_results_text(saved.results, ["results"])
    return saved, kind


def parse_patient_file(data: bytes) -> SavedPatientFile:
    """A whole-patient file → its validated content (raises as
    :func:`parse_analysis_file`); the correction links must point to analyses earlier
    in the same file."""
    if len(data) > MAX_FILE_BYTES:
        raise FileTooLarge()
    raw = _load_json(data)
    if not isinstance(raw, dict):
        raise _reject([], "not a HIPSTRESS patient file (a JSON object expected)",
                      "model_type")
    if raw.get("format") != FORMAT_PATIENT:
        msg = ("this is a single analysis: import it with POST /api/v1/analyses/import"
               if raw.get("format") == FORMAT_ANALYSIS or "inputs" in raw
               else f"not a HIPSTRESS patient file (format {FORMAT_PATIENT} expected)")
        raise _reject(["format"], msg, "format")
    try:
        saved = SavedPatientFile.model_validate(raw)
    except ValidationError as exc:
        raise _validation_errors(exc, []) from None
    seen: set[int] = set()
    for i, a in enumerate(saved.analyses):
        _check_depth(a.results, ["analyses", i, "results"])
        _check_results_text(a.results, ["analyses", i, "results"])
        if a.id is None:
            raise _reject(["analyses", i, "id"], "every analysis of a patient file needs "
                                                 "its id", "missing")
        if a.id in seen:
            raise _reject(["analyses", i, "id"], f"id {a.id} is given twice", "duplicate")
        seen.add(a.id)
    for i, a in enumerate(saved.analyses):
        if a.previous_id is not None and (a.previous_id not in seen
                                          or a.previous_id >= (a.id or 0)):
            raise _reject(["analyses", i, "previous_id"],
                          f"analysis {a.id} corrects analysis {a.previous_id}, which is not "
                          "an earlier analysis of this file", "previous_id")
    return saved


def _check_depth(obj: Any, loc: list[str | int]) -> None:
    stack = [(obj, 0)]
    while stack:
        cur, depth = stack.pop()
        if depth > _MAX_DEPTH:
            raise _reject(loc, "nested too deeply", "depth")
        if isinstance(cur, dict):
            stack.extend((v, depth + 1) for v in cur.values())
        elif isinstance(cur, list):
            stack.extend((v, depth + 1) for v in cur)


# --- writing files -------------------------------------------------------------------

def _patient_block(p: Patient) -> dict[str, Any]:
    return {"identifier": p.identifier, "name": p.name, "sex": p.sex,
            "birth_date": p.birth_date.isoformat() if p.birth_date else None,
            "side": p.side, "notes": p.notes}


def saved_analysis(session: Session, a: Analysis, user: User) -> dict[str, Any]:
    """What "Save JSON" / "Save CSV" write: the record of ``analysis_public``, ``format``
    and, for users who may see patients, the ``patient`` block (so that the file can be
    imported into another installation, where patient ids mean nothing)."""
    out: dict[str, Any] = {"format": FORMAT_ANALYSIS, **analysis_public(a)}
    if a.patient_id is not None and user.may_see_patients:
        p = session.get(Patient, a.patient_id)
        if p is not None:
            out["patient"] = _patient_block(p)
    return out


def patient_file(session: Session, patient_id: int, user: User, *,
                 channel: str = "web") -> dict[str, Any]:
    """A whole patient as one file (the record and every analysis, oldest first);
    audited as ``patient.export``."""
    p = get_patient_for_user(session, patient_id, user)
    items = session.scalars(select(Analysis).where(Analysis.patient_id == p.id)
                            .order_by(Analysis.id))
    out = {"format": FORMAT_PATIENT, "exported_at": utcnow().isoformat(),
           "patient": _patient_block(p), "analyses": [analysis_public(a) for a in items]}
    audit.record_access(session, user=user, action="patient.export", entity="patient",
                        entity_id=p.id, channel=channel)
    return out


def _check_results_text(results: dict[str, Any], loc: list[str | int]) -> None:
    """Refuse a file whose results hold text that may not be stored (a lone surrogate,
    NUL, control characters): they are quoted in the provenance, and a stored lone
    surrogate would make every later read of the record fail."""
    found = json_text_problem(results)
    if found is not None:
        where, problem = found
        raise _reject([*loc, *where], f"text {problem}", "text")


# --- importing -----------------------------------------------------------------------

def _provenance(saved: SavedAnalysis, fmt: str) -> dict[str, Any]:
    return {
        "format": fmt,
        "original_id": saved.id,
        "original_previous_id": saved.previous_id,
        "original_created_at": saved.created_at.isoformat() if saved.created_at else None,
        "original_created_by": saved.created_by,
        "original_model_version": saved.model_version,
        "original_superseded_by": saved.superseded_by,
        "tolerance": {"relative": REL_TOL, "absolute": ABS_TOL},
    }


def _key(saved: SavedAnalysis) -> str:
    return import_key(saved.id, saved.created_at, saved.inputs.model_dump(mode="json"))


def _store(session: Session, saved: SavedAnalysis, fmt: str, *, user: User,
           patient_id: int | None, previous_id: int | None, channel: str,
           superseded_in_source: bool) -> Analysis:
    """Recompute and store one analysis of a file (transaction left open)."""
    a = create_analysis(session, saved.inputs, user=user, patient_id=patient_id,
                        previous_id=previous_id, channel=channel, commit=False)
    diff = differences(saved.results, a.results, from_csv=fmt == "csv")
    # Set before the transaction ends: nobody has seen the record yet.
    a.provenance = {**_provenance(saved, fmt), "n_differences": len(diff),
                    "differences": diff[:_MAX_LISTED]}
    a.import_key = _key(saved)
    a.superseded_in_source = superseded_in_source
    audit.record(session, user=user, action="analysis.import", entity="analysis",
                 entity_id=a.id, channel=channel)
    return a


def _check_block(p: Patient, block: SavedPatient) -> None:
    check_same_patient(p, name=block.name, sex=block.sex, birth_date=block.birth_date)


def _target_patient(session: Session, saved: SavedAnalysis, user: User,
                    into: int | None, channel: str) -> int | None:
    if into is not None:
        p = get_patient_for_user(session, into, user)
        if saved.patient is not None:
            if not same_identifier(saved.patient.identifier, p.identifier):
                raise _reject(["patient", "identifier"], "the file is of another patient "
                              "(its identifier differs from this patient's)",
                              "patient_mismatch")
            _check_block(p, saved.patient)
        return p.id
    if saved.patient is None:
        return None
    if not user.may_see_patients:
        raise Forbidden("your role may import analyses without patient data only; this "
                        "file holds a patient record")
    found = find_by_identifier(session, saved.patient.identifier, user)
    if found is not None:
        _check_block(found, saved.patient)
        return found.id
    data = PatientData.model_validate(saved.patient.model_dump())
    return create_patient(session, data, user=user, channel=channel, commit=False).id


def import_analysis(session: Session, saved: SavedAnalysis, fmt: str, *, user: User,
                    patient_id: int | None = None, channel: str = "web") -> Analysis:
    """Import a saved analysis as a new one, recomputed by the current model.

    Parameters
    ----------
    saved : SavedAnalysis
        From :func:`parse_analysis_file`.
    fmt : {"json", "csv"}
        The file's kind (CSV values are compared as the CSV writes them).
    patient_id : int, optional
        The patient the file is uploaded to (its page); the file's ``patient`` block, if
        any, must name the same identifier. Without it, the block's identifier finds the
        patient (created with the file's fields if missing); a file without a block gives
        an analysis without patient.

    Returns
    -------
    Analysis
        Superseded in the source archive (never current) when the file says it was
        superseded there.

    Raises
    ------
    AlreadyImported
        The same file (:func:`app.services.archive_history.import_key`) was imported
        for this patient before (409, naming that analysis).
    PatientMismatch
        The block's identifier is a stored patient's, its name, sex or birth date are
        not (409).
    FileRejected, Forbidden, NotFound, Conflict, hipmodel.ModelDomainError
        Nothing is stored then. Researchers may import files without patient data only.
    """
    target: int | None = None
    try:
        target = _target_patient(session, saved, user, patient_id, channel)
        earlier = find_imported(session, _key(saved), patient_id=target, user=user)
        if earlier is not None:
            raise AlreadyImported(earlier)
        a = _store(session, saved, fmt, user=user, patient_id=target, previous_id=None,
                   channel=channel,
                   superseded_in_source=saved.superseded_in_source
                   or saved.superseded_by is not None)
        session.commit()
    except IntegrityError:
        # the same file imported concurrently: the unique key refused the second one
        session.rollback()
        earlier = find_imported(session, _key(saved), patient_id=target, user=user)
        if earlier is None:
            raise
        raise AlreadyImported(earlier) from None
    except BaseException:
        session.rollback()
        raise
    return a


def import_patient(session: Session, saved: SavedPatientFile, *, user: User,
                   channel: str = "web") -> tuple[Patient, list[Analysis]]:
    """Import a whole-patient file: a new patient record and every analysis,
    recomputed, with the correction links remapped to the new ids; all or nothing.

    Raises
    ------
    Conflict
        When a patient with the file's identifier exists already.
    FileRejected
        Also when an analysis lies outside the model's validity (its index named).
    Forbidden
        For researchers.
    """
    try:
        data = PatientData.model_validate(saved.patient.model_dump())
        p = create_patient(session, data, user=user, channel=channel, commit=False)
        new_ids: dict[int, int] = {}
        stored = []
        order = sorted(range(len(saved.analyses)),
                       key=lambda i: saved.analyses[i].id or 0)
        # Superseded in the file by an analysis the file holds: linked here; by one it
        # does not hold: superseded in the source archive.
        corrected = {a.previous_id for a in saved.analyses}
        for i in order:
            item = saved.analyses[i]
            prev = new_ids[item.previous_id] if item.previous_id is not None else None
            try:
                a = _store(session, item, "patient", user=user, patient_id=p.id,
                           previous_id=prev, channel=channel,
                           superseded_in_source=item.superseded_in_source
                           or (item.superseded_by is not None and item.id not in corrected))
            except ModelDomainError as exc:
                raise FileRejected([{"loc": ["body", "analyses", i, "inputs"],
                                     "msg": str(exc),
                                     "type": f"model_domain.{exc.reason}"}]) from None
            assert item.id is not None  # parse_patient_file requires it
            new_ids[item.id] = a.id
            stored.append(a)
        audit.record(session, user=user, action="patient.import", entity="patient",
                     entity_id=p.id, channel=channel)
        session.commit()
    except BaseException:
        session.rollback()
        raise
    for a in stored:  # loaded before its correction was stored
        session.expire(a, ["superseded_by"])
    return p, stored
