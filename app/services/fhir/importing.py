"""Import of a Patient or a ``transaction`` Bundle (Patient + Observation): the patient
record created or completed, the analysis created, all in one database transaction."""

from __future__ import annotations

from typing import Any

from sqlalchemy.orm import Session

from app.models import Patient, User
from app.services import analyses as analyses_service
from app.services import audit
from app.services.errors import Conflict
from app.services.fhir.codes import _dump
from app.services.fhir.parsing import (
    FhirInvalid,
    _observation_inputs,
    _patient_data,
    _validate,
)
from app.services.patients import PatientData, create_patient, find_by_identifier


def _apply_patient(session: Session, data: PatientData, side: str | None, *, user: User,
                   path: str) -> tuple[Patient, bool]:
    """Create the patient, or fill in what the record lacks (records are never changed
    otherwise: a differing value is refused). The observation's laterality ``side`` is
    the analysis' side; it becomes the patient's recorded side only for a record that
    has none (the other hip of a patient is a new analysis, not a conflict)."""
    if side is not None and data.side is None:
        data = data.model_copy(update={"side": side})
    p = find_by_identifier(session, data.identifier, user)
    if p is None:
        try:
            return create_patient(session, data, user=user, channel="api", commit=False,
                                  savepoint=True), True
        except Conflict:
            # Lost the race to another import of the same new MRN (its insert committed
            # after our look-up): the record exists now, so this one completes it.
            p = find_by_identifier(session, data.identifier, user)
            if p is None:
                raise
    if p.is_deleted:
        raise FhirInvalid([(path, "the patient record is deleted; restore it first")], 409)
    changed = False
    names = {"name": "name[0]", "sex": "gender", "birth_date": "birthDate", "side": ""}
    for field, element in names.items():
        new, old = getattr(data, field), getattr(p, field)
        if new is None or new == old or (field == "side" and old is not None):
            continue
        if old is not None:
            where = f"{path}.{element}" if element else "Observation.bodySite"
            raise FhirInvalid([(where, f"differs from the stored patient record "
                                f"({field}); HIPSTRESS records are corrected in the "
                                "application, not by import")], 409)
        setattr(p, field, new)
        changed = True
    if changed:
        session.flush()
        audit.record(session, user=user, action="patient.update", entity="patient",
                     entity_id=p.id, channel="api")
    return p, False


def _entry(ref: str, status: str) -> dict[str, Any]:
    return {"response": {"status": status, "location": ref}}


def import_resource(session: Session, body: Any, *, user: User, identifier_system: str,
                    base_url: str) -> dict[str, Any]:
    """Import a ``Patient`` or a ``transaction`` Bundle (Patient + Observation of the
    radiograph parameters), all in one database transaction.

    Returns
    -------
    dict
        A ``transaction-response`` Bundle: the Patient (``201 Created`` or ``200 OK``)
        and, with an Observation, the created analysis as ``Observation/analysis-N``.

    Raises
    ------
    FhirInvalid
        Naming the element (FHIRPath) and why; nothing is stored.
    """
    from fhir.resources.R4B.bundle import Bundle

    if not isinstance(body, dict):
        raise FhirInvalid([("", "the body must be a JSON object (a FHIR resource)")])
    rtype = body.get("resourceType")
    try:
        if rtype == "Patient":
            data = _patient_data(body, "Patient", identifier_system)
            p, created = _apply_patient(session, data, None, user=user, path="Patient")
            entries = [_entry(f"Patient/patient-{p.id}", "201 Created" if created else "200 OK")]
        elif rtype == "Bundle":
            entries = _import_bundle(session, body, user=user, system=identifier_system)
        else:
            raise FhirInvalid([("resourceType", "must be Patient or Bundle (type "
                                "transaction)")])
        out = {"resourceType": "Bundle", "type": "transaction-response", "entry": entries}
        result = _dump(Bundle.model_validate(out))
        session.commit()
        return result
    except BaseException:
        session.rollback()
        raise


def _import_bundle(session: Session, body: dict[str, Any], *, user: User,
                   system: str) -> list[dict[str, Any]]:
    from fhir.resources.R4B.bundle import Bundle

    if body.get("type") != "transaction":
        raise FhirInvalid([("Bundle.type", "must be 'transaction'")])
    _validate(Bundle, body, "Bundle")
    patients, observations = [], []
    for i, entry in enumerate(body.get("entry") or []):
        res = entry.get("resource") or {}
        path = f"Bundle.entry[{i}].resource"
        if res.get("resourceType") == "Patient":
            patients.append((i, entry, path))
        elif res.get("resourceType") == "Observation":
            observations.append((i, entry, path))
        else:
            raise FhirInvalid([(f"{path}.resourceType", "only Patient and Observation "
                                "are accepted")])
    if len(patients) != 1:
        raise FhirInvalid([("Bundle.entry", "needs exactly one Patient")])
    if len(observations) > 1:
        raise FhirInvalid([("Bundle.entry", "at most one Observation (one hip) per bundle")])
    _, pentry, ppath = patients[0]
    data = _patient_data(pentry["resource"], ppath, system)
    inputs = side = None
    if observations:
        _, oentry, opath = observations[0]
        subject = (oentry["resource"].get("subject") or {}).get("reference")
        refs = {pentry.get("fullUrl"), f"Patient/{pentry['resource'].get('id')}"} - {
            None, "Patient/None"}
        if subject not in refs:
            raise FhirInvalid([(f"{opath}.subject", "must reference the bundle's Patient "
                                "(its fullUrl)")])
        inputs, side = _observation_inputs(oentry["resource"], opath)
        inputs = inputs.model_copy(update={"side": side})
    p, created = _apply_patient(session, data, side, user=user, path=ppath)
    entries = [_entry(f"Patient/patient-{p.id}", "201 Created" if created else "200 OK")]
    if inputs is not None:
        a = analyses_service.create_analysis(session, inputs, user=user, patient_id=p.id,
                                             channel="api", commit=False)
        entries.append(_entry(f"Observation/analysis-{a.id}", "201 Created"))
    return entries
