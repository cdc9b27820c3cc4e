"""Export of a stored analysis as a FHIR R4B Bundle of type ``collection``: the
Patient, the Observation of the inputs and results (laterality, corrections), and the
DiagnosticReport with the reading and the PDF."""

from __future__ import annotations

import base64
import uuid
from typing import Any

from sqlalchemy.orm import Session

from app.core.numbers import finite_float
from app.models import Analysis, Patient, User
from app.services import analyses as analyses_service
from app.services.fhir.codes import (
    CONCEPTS_OTHER,
    CRITERIA_CODES,
    EXT_LATERALITY,
    EXT_SUPERSEDED_BY,
    INPUT_CODES,
    INTACT_SUFFIX,
    LOINC,
    LOINC_BODY_WEIGHT,
    NECROSIS_CODES,
    OBS_CATEGORY,
    READINGS,
    RESULT_CODES,
    SCT_HIP_JOINT,
    SCT_LATERALITY,
    SCT_SIDE,
    SNOMED,
    UCUM,
    V2_0074,
    _cs_coding,
    _dump,
)


def _qty(value: float, unit: str) -> dict[str, Any]:
    # UCUM "1" is written as the unit "1" (dimensionless) in Quantity.unit too.
    return {"value": value, "unit": unit, "system": UCUM, "code": unit}


def _num(v: Any) -> float | None:
    return finite_float(v)


def _uuid(kind: str, base_url: str, rid: int) -> str:
    # Stable per installation and record, so that two exports of one analysis match.
    return "urn:uuid:" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"{base_url}{kind}/{rid}"))


def _result_values(a: dict[str, Any]) -> list[tuple[str, str, str, float]]:
    """(code, display, unit, value) of every result of ``analysis_public`` output ``a``."""
    s = a["summary"]
    res = a["results"]
    necrosis = s["basis"] == "necrosis"
    out: list[tuple[str, str, str, float]] = []
    values = dict(s)
    bw = _num(res.get("body_weight_n"))
    values["body_weight_n"] = bw
    values["R_n"] = None if bw is None or _num(s["R_bw"]) is None else s["R_bw"] * bw
    for key, (code, display, unit) in RESULT_CODES.items():
        v = _num(values.get(key))
        if v is not None:
            label = display + (" — necrotic head" if necrosis and key in s.get(
                "intact", {}) else "")
            out.append((code, label, unit, v))
    for key, v in (s.get("intact") or {}).items():
        if key in RESULT_CODES and _num(v) is not None:
            code, display, unit = RESULT_CODES[key]
            out.append((code + INTACT_SUFFIX, display + " — intact head", unit, float(v)))
    return out


def _observation(a: dict[str, Any], patient: Patient | None, patient_ref: str | None,
                 base_url: str) -> dict[str, Any]:
    inputs = a["inputs"]
    comps: list[dict[str, Any]] = []
    for key, (code, display, unit) in INPUT_CODES.items():
        comps.append({"code": {"coding": [_cs_coding(code, display)], "text": display},
                      "valueQuantity": _qty(float(inputs[key]), unit)})
    if inputs.get("weight_kg") is not None:
        comps.append({"code": {"coding": [{"system": LOINC, "code": LOINC_BODY_WEIGHT[0],
                                           "display": LOINC_BODY_WEIGHT[1]}],
                               "text": "Body weight"},
                      "valueQuantity": _qty(float(inputs["weight_kg"]), "kg")})
    for key, (code, display, unit) in NECROSIS_CODES.items():
        if inputs.get("necrosis"):
            comps.append({"code": {"coding": [_cs_coding(code, display)], "text": display},
                          "valueQuantity": _qty(float(inputs["necrosis"][key]), unit)})
    for code, display, unit, value in _result_values(a):
        comps.append({"code": {"coding": [_cs_coding(code, display)], "text": display},
                      "valueQuantity": _qty(value, unit)})
    for crit in a["results"]["classification"]["criteria"]:
        code, display = CRITERIA_CODES[crit["name"]]
        cat = crit["category"] if crit.get("evaluated") else "incomplete"
        if not crit.get("evaluated"):
            words = f"Not evaluated: {crit.get('reason')}"
        else:  # graded: the value against its threshold, the normal range
            extra = "; ".join(x for x in (crit.get("against"),
                                          crit.get("normal_range") and
                                          f"normal {crit['normal_range']}") if x)
            words = READINGS[cat] + (f" ({extra})" if extra else "")
        comps.append({"code": {"coding": [_cs_coding(code, display)], "text": display},
                      "valueCodeableConcept": {"coding": [_cs_coding(cat, READINGS[cat])],
                                               "text": words}})
    reading = a["summary"]["reading"]
    comps.append({"code": {"coding": [_cs_coding("reading", CONCEPTS_OTHER["reading"])]},
                  "valueCodeableConcept": {"coding": [_cs_coding(reading, READINGS[reading])],
                                           "text": READINGS[reading]}})
    notes = [{"text": a["results"]["classification"].get("note") or ""}]
    if a["summary"]["basis"] == "necrosis":
        notes.insert(0, {"text": "With a necrosis of the femoral head: the results and the "
                                 "reading are those of the necrotic head (the patient's "
                                 "state); components coded *-intact give the intact head."})
    obs: dict[str, Any] = {
        "resourceType": "Observation",
        "id": f"analysis-{a['id']}",
        "identifier": [{"system": base_url + "api/v1/analyses", "value": str(a["id"])}],
        "status": "final",
        "category": [{"coding": [{"system": OBS_CATEGORY, "code": "imaging",
                                  "display": "Imaging"}]}],
        "code": {"coding": [_cs_coding("hip-stress-analysis",
                                       CONCEPTS_OTHER["hip-stress-analysis"])],
                 "text": "Hip joint force and contact stress"},
        "effectiveDateTime": a["created_at"],
        "issued": a["created_at"],
        "method": {"coding": [_cs_coding("hip-stress-analysis",
                                         CONCEPTS_OTHER["hip-stress-analysis"])],
                   "text": f"HIPSTRESS model {a['model_version']} (reduction model of the "
                           "hip in one-legged stance and contact stress, Daniel 2004)"},
        "component": comps,
        "note": [n for n in notes if n["text"]],
    }
    if patient_ref is not None:
        obs["subject"] = {"reference": patient_ref}
    site: dict[str, Any] = {"coding": [{"system": SNOMED, "code": SCT_HIP_JOINT[0],
                                        "display": SCT_HIP_JOINT[1]}], "text": "Hip joint"}
    side = inputs.get("side")  # the analysed hip, stored on the analysis
    if side in SCT_SIDE:
        code, display = SCT_SIDE[side]
        # Post-coordinated expression (hip joint : laterality = side) and, for systems
        # that read no expressions, the laterality as an extension.
        site["coding"].insert(0, {"system": SNOMED,
                                  "code": f"{SCT_HIP_JOINT[0]}:{SCT_LATERALITY}={code}",
                                  "display": f"{display} hip joint"})
        site["extension"] = [{"url": EXT_LATERALITY, "valueCodeableConcept": {
            "coding": [{"system": SNOMED, "code": code, "display": display}]}}]
        site["text"] = f"{display} hip joint"
    obs["bodySite"] = site
    if a.get("previous_id") is not None:
        obs["derivedFrom"] = [{"reference": f"Observation/analysis-{a['previous_id']}",
                               "identifier": {"system": base_url + "api/v1/analyses",
                                              "value": str(a["previous_id"])},
                               "display": f"analysis {a['previous_id']}, corrected by "
                                          "this one"}]
    return obs


def _superseded(a: dict[str, Any], base_url: str) -> dict[str, Any]:
    return {"url": EXT_SUPERSEDED_BY, "valueReference": {
        "reference": f"Observation/analysis-{a['superseded_by']}",
        "identifier": {"system": base_url + "api/v1/analyses",
                       "value": str(a["superseded_by"])},
        "display": f"superseded by analysis {a['superseded_by']}"}}


def _patient_resource(p: Patient, system: str) -> dict[str, Any]:
    # Only the personal data we hold; the notes stay inside HIPSTRESS.
    res: dict[str, Any] = {"resourceType": "Patient", "id": f"patient-{p.id}",
                           "identifier": [{"system": system, "value": p.identifier}]}
    if p.name:
        res["name"] = [{"text": p.name}]
    if p.sex:
        res["gender"] = p.sex
    if p.birth_date:
        res["birthDate"] = p.birth_date.isoformat()
    return res


def _conclusion(a: dict[str, Any]) -> str:
    s = a["summary"]
    c = a["results"]["classification"]
    head = "the necrotic femoral head" if s["basis"] == "necrosis" else "the hip"
    parts = []
    for crit in c["criteria"]:
        cat = crit["category"] if crit.get("evaluated") else "incomplete"
        parts.append(f"{crit['name'].replace('_', ' ')}: {cat.replace('_', ' ')}")
    graded = s.get("headline")
    text = (f"Reading of {head}: {READINGS[s['reading']]}"
            f"{f' — {graded}' if graded else ''} ({'; '.join(parts)}).")
    if s.get("stress_message"):
        text += f" No contact stress: {s['stress_message']}."
    if s["basis"] == "necrosis" and s.get("intact"):
        text += f" Intact head: {str(s['intact'].get('reading')).replace('_', ' ')}."
    if a.get("superseded_by") is not None:
        text += f" Superseded by analysis {a['superseded_by']}."
    return text


def analysis_bundle(session: Session, a: Analysis, user: User, *, pdf: bytes,
                    base_url: str, identifier_system: str) -> dict[str, Any]:
    """The analysis as a FHIR R4B Bundle of type ``collection``.

    Parameters
    ----------
    a : Analysis
        A stored analysis visible to ``user``.
    pdf : bytes
        Its report (``DiagnosticReport.presentedForm``).
    base_url : str
        This installation's base URL ending in ``/`` (identifier systems of analyses).
    identifier_system : str
        System of the patient identifier (the hospital's MRN namespace).

    Returns
    -------
    dict
        JSON of the bundle (validated with ``fhir.resources.R4B``): Patient (when the
        analysis has one and ``user`` may see it), Observation, DiagnosticReport.
    """
    from fhir.resources.R4B.bundle import Bundle

    pub = analyses_service.analysis_public(a)
    patient = session.get(Patient, a.patient_id) if (
        a.patient_id is not None and user.may_see_patients) else None
    entries: list[dict[str, Any]] = []
    patient_ref = None
    if patient is not None:
        patient_ref = _uuid("patients", base_url, patient.id)
        entries.append({"fullUrl": patient_ref,
                        "resource": _patient_resource(patient, identifier_system)})
    obs = _observation(pub, patient, patient_ref, base_url)
    obs_ref = _uuid("analyses", base_url, a.id)
    reading = pub["summary"]["reading"]
    report: dict[str, Any] = {
        "resourceType": "DiagnosticReport",
        "id": f"report-{a.id}",
        "status": "final",
        "category": [{"coding": [{"system": V2_0074, "code": "RAD",
                                  "display": "Radiology"}]}],
        "code": {"coding": [_cs_coding("hip-stress-report",
                                       CONCEPTS_OTHER["hip-stress-report"])],
                 "text": "Hip joint force and contact stress report"},
        "effectiveDateTime": pub["created_at"],
        "issued": pub["created_at"],
        "result": [{"reference": obs_ref}],
        "conclusion": _conclusion(pub),
        "conclusionCode": [{"coding": [_cs_coding(reading, READINGS[reading])],
                            "text": READINGS[reading]}],
        "presentedForm": [{"contentType": "application/pdf", "language": "en",
                           "data": base64.b64encode(pdf).decode("ascii"),
                           "title": f"hipstress-analysis-{a.id}.pdf"}],
    }
    if patient_ref is not None:
        report["subject"] = {"reference": patient_ref}
    if pub.get("superseded_by") is not None:
        ext = [_superseded(pub, base_url)]
        obs["extension"] = ext
        report["extension"] = ext
        obs["note"].insert(0, {"text": f"Superseded by analysis {pub['superseded_by']}: "
                                       "this record stays as it was measured; use the "
                                       "correction."})
    entries.append({"fullUrl": obs_ref, "resource": obs})
    entries.append({"fullUrl": _uuid("reports", base_url, a.id), "resource": report})
    bundle = {"resourceType": "Bundle", "type": "collection",
              "timestamp": pub["created_at"],
              "identifier": {"system": base_url + "api/v1/analyses",
                             "value": f"{a.id}/fhir"},
              "entry": entries}
    return _dump(Bundle.model_validate(bundle))
