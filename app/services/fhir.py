"""HL7 FHIR R4B: export of a stored analysis as a Bundle, import of a Patient and an
Observation of radiograph measurements, and the HIPSTRESS CodeSystem.

Every resource is built as JSON and validated by the ``fhir.resources.R4B`` models before
it leaves (they check structure, not terminology: the codes are checked here). The
profile — codes, units, how corrections and necroses are expressed — is described in
``docs/integration.md``.

Corrections: analyses are immutable, so a superseded analysis is still a ``final``
Observation (its numbers are what was measured then). The bundle of a superseded analysis
carries the extension :data:`EXT_SUPERSEDED_BY` (a reference to the correcting analysis)
and a note; the correction's Observation has ``derivedFrom`` the previous one. The
statuses ``amended`` / ``entered-in-error`` would claim that the old record itself was
changed or wrong, which it is not.
"""

from __future__ import annotations

import base64
import math
import uuid
from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session

from app.models import Analysis, Patient, User
from app.schemas.inputs import HipInputs
from app.services import analyses as analyses_service
from app.services import audit
from app.services.errors import DomainError
from app.services.patients import PatientData, create_patient, find_by_identifier

__all__ = [
    "CODESYSTEM_URL",
    "DEFAULT_IDENTIFIER_SYSTEM",
    "FHIR_JSON",
    "FhirInvalid",
    "codesystem",
    "analysis_bundle",
    "import_resource",
    "operation_outcome",
]

FHIR_JSON = "application/fhir+json"
#: Canonical URL of the HIPSTRESS CodeSystem. It is an identifier that stays the same on
#: every installation (so that bundles move between them); each installation serves the
#: resource at ``/fhir/CodeSystem/hipstress``.
CODESYSTEM_URL = "https://hipstress.example/fhir/CodeSystem/hipstress"
_SD = "https://hipstress.example/fhir/StructureDefinition/"
#: Extension on the Observation and DiagnosticReport of a superseded analysis.
EXT_SUPERSEDED_BY = _SD + "superseded-by"
#: Extension on ``Observation.bodySite``: the laterality (SNOMED CT qualifier value).
EXT_LATERALITY = _SD + "laterality"
#: Default system of the patient identifier (``HIPSTRESS_FHIR_IDENTIFIER_SYSTEM``).
DEFAULT_IDENTIFIER_SYSTEM = "urn:hipstress:patient-identifier"
LOINC = "http://loinc.org"
SNOMED = "http://snomed.info/sct"
UCUM = "http://unitsofmeasure.org"
OBS_CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"
V2_0074 = "http://terminology.hl7.org/CodeSystem/v2-0074"

#: LOINC body weight.
LOINC_BODY_WEIGHT = ("29463-7", "Body weight")
#: SNOMED CT: hip joint structure, laterality attribute and the left/right qualifiers.
SCT_HIP_JOINT = ("24136001", "Hip joint structure")
SCT_LATERALITY = "272741003"
SCT_SIDE = {"left": ("7771000", "Left"), "right": ("24028007", "Right")}

# (code, display, UCUM unit) of every input, keyed by the HipInputs field.
INPUT_CODES: dict[str, tuple[str, str, str]] = {
    "l_mm": ("interhip-distance", "l: interhip distance (between the femoral head centres)",
             "mm"),
    "c_mm": ("pelvic-width", "C: pelvic width", "mm"),
    "h_mm": ("pelvic-height", "H: pelvic height", "mm"),
    "z_mm": ("trochanter-horizontal", "z: horizontal position of the greater trochanter",
             "mm"),
    "x_mm": ("trochanter-vertical", "x: vertical position of the greater trochanter", "mm"),
    "r_mm": ("femoral-head-radius", "r: femoral head radius", "mm"),
    "ce_deg": ("centre-edge-angle", "ϑCE: centre-edge angle of Wiberg", "deg"),
}
NECROSIS_CODES: dict[str, tuple[str, str, str]] = {
    "theta_deg": ("necrosis-theta", "Necrosis: polar angle of the centre of the necrotic "
                  "cap", "deg"),
    "phi_deg": ("necrosis-phi", "Necrosis: azimuth of the centre of the necrotic cap "
                "(0° medial, 90° anterior, 180° lateral)", "deg"),
    "size_deg": ("necrosis-size", "Necrosis: angular radius of the necrotic cap", "deg"),
}
# Results: (code, display, UCUM unit); the key is the ``summary`` key, or a top-level
# result computed in :func:`_result_values`.
RESULT_CODES: dict[str, tuple[str, str, str]] = {
    "R_bw": ("resultant-force-bw", "R/W_B: hip joint resultant force per body weight", "1"),
    "R_n": ("resultant-force", "R: hip joint resultant force", "N"),
    "body_weight_n": ("body-weight-force", "W_B: body weight (force)", "N"),
    "theta_R_deg": ("resultant-force-angle", "ϑR: inclination of the resultant force from "
                    "the vertical", "deg"),
    "pole_theta_deg": ("stress-pole-angle", "Θ: angle of the stress pole from the vertical",
                       "deg"),
    "pmax_bw": ("peak-stress-bw", "p_max/W_B: peak contact stress per body weight", "/m2"),
    "pmax_mpa": ("peak-stress", "p_max: peak contact stress", "MPa"),
    "gradient_index_bw": ("stress-gradient-bw", "G_p/W_B: stress-gradient index per body "
                          "weight", "/m3"),
    "gradient_index_mpa_per_m": ("stress-gradient", "G_p: stress-gradient index", "MPa/m"),
    "functional_angle_deg": ("functional-angle", "ϑF: functional angle of the "
                             "weight-bearing area", "deg"),
}
#: Stress results of the intact head, given beside the necrotic head's with a necrosis.
INTACT_SUFFIX = "-intact"
CRITERIA_CODES = {
    "centre_edge_angle": ("criterion-centre-edge-angle", "Reading of the centre-edge angle"),
    "stress_gradient": ("criterion-stress-gradient", "Reading of the stress-gradient index"),
    "peak_stress": ("criterion-peak-stress", "Reading of the peak contact stress"),
}
READINGS = {
    "normal": "Normal",
    "borderline": "Borderline",
    "dysplastic": "Dysplastic",
    "at_risk": "At risk (peak contact stress above the threshold)",
    "incomplete": "Incomplete (a criterion could not be evaluated)",
}
CONCEPTS_OTHER = {
    "hip-stress-analysis": "Hip joint force and contact stress from an AP radiograph "
                           "(HIPSTRESS analysis)",
    "hip-stress-report": "HIPSTRESS report of hip joint force and contact stress",
    "reading": "Clinical reading of the hip (overall)",
}


def _cs_coding(code: str, display: str) -> dict[str, str]:
    return {"system": CODESYSTEM_URL, "code": code, "display": display}


def codesystem() -> dict[str, Any]:
    """The HIPSTRESS CodeSystem (FHIR R4B), every code of the profile with its display
    (and, for quantities, the UCUM unit in the definition)."""
    concepts: list[dict[str, str]] = []
    for code, display, unit in [*INPUT_CODES.values(), *NECROSIS_CODES.values()]:
        concepts.append({"code": code, "display": display,
                         "definition": f"{display} [{unit}] (input, measured on the AP "
                                       "radiograph)"})
    for code, display, unit in RESULT_CODES.values():
        concepts.append({"code": code, "display": display,
                         "definition": f"{display} [{unit}] (result)"})
        if code not in ("resultant-force-bw", "resultant-force", "body-weight-force",
                        "resultant-force-angle"):
            concepts.append({"code": code + INTACT_SUFFIX, "display": display +
                             " (intact head)", "definition": f"{display} [{unit}] of the "
                             "intact femoral head, given beside the necrotic head's"})
    for code, display in CRITERIA_CODES.values():
        concepts.append({"code": code, "display": display,
                         "definition": display + " (value: a reading code)"})
    for code, display in READINGS.items():
        concepts.append({"code": code, "display": display, "definition": display})
    for code, display in CONCEPTS_OTHER.items():
        concepts.append({"code": code, "display": display, "definition": display})
    cs = {
        "resourceType": "CodeSystem",
        "id": "hipstress",
        "url": CODESYSTEM_URL,
        "version": "1",
        "name": "HIPSTRESS",
        "title": "HIPSTRESS codes: radiograph parameters, results and readings",
        "status": "active",
        "experimental": False,
        "publisher": "HIPSTRESS",
        "description": "Codes of the HIPSTRESS FHIR profile for quantities that have no "
                       "LOINC or SNOMED CT code (body weight uses LOINC 29463-7, the hip "
                       "and its laterality SNOMED CT).",
        "caseSensitive": True,
        "content": "complete",
        "count": len(concepts),
        "concept": concepts,
    }
    from fhir.resources.R4B.codesystem import CodeSystem

    return _dump(CodeSystem.model_validate(cs))


def _dump(model: Any) -> dict[str, Any]:
    out: dict[str, Any] = model.model_dump(mode="json", exclude_none=True)
    return out


def _qty(value: float, unit: str) -> dict[str, Any]:
    # UCUM "1" is written as the unit "1" (dimensionless) in Quantity.unit too.
    return {"value": value, "unit": unit, "system": UCUM, "code": unit}


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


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
        comps.append({"code": {"coding": [_cs_coding(code, display)], "text": display},
                      "valueCodeableConcept": {"coding": [_cs_coding(cat, READINGS[cat])],
                                               "text": READINGS[cat]}})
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
    side = patient.side if patient is not None else None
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
    text = (f"Reading of {head}: {READINGS[s['reading']]} ({'; '.join(parts)}).")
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


# ----------------------------------------------------------------------------- import


class FhirInvalid(DomainError):
    """A resource we cannot accept: ``issues`` are (FHIRPath expression, message)."""

    status_code = 422

    def __init__(self, issues: list[tuple[str, str]], status_code: int = 422) -> None:
        super().__init__("; ".join(f"{e}: {m}" for e, m in issues))
        self.issues = issues
        self.status_code = status_code


def operation_outcome(issues: list[tuple[str, str]], *, code: str = "invalid"
                      ) -> dict[str, Any]:
    """An OperationOutcome with one ``error`` issue per (expression, message)."""
    return {"resourceType": "OperationOutcome", "issue": [
        {"severity": "error", "code": code, "diagnostics": msg,
         "expression": [expr] if expr else []} for expr, msg in issues]}


def _fhirpath(root: str, loc: tuple[Any, ...]) -> str:
    out = root
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}"
    return out


def _validate(cls: Any, data: dict[str, Any], root: str) -> Any:
    try:
        return cls.model_validate(data)
    except ValidationError as exc:
        issues = []
        for e in exc.errors()[:20]:
            loc = tuple(p for p in e.get("loc", ()) if p != "__root__")
            issues.append((_fhirpath(root, loc), str(e.get("msg", "invalid"))))
        raise FhirInvalid(issues) from None
    except Exception as exc:  # noqa: BLE001 - fhir_core raises plain errors for some input
        raise FhirInvalid([(root, f"not a valid {root}: {exc}")]) from None


def _patient_data(res: dict[str, Any], path: str, system: str) -> PatientData:
    from fhir.resources.R4B.patient import Patient as FhirPatient

    _validate(FhirPatient, res, path)
    idents = res.get("identifier") or []
    mine = [i for i, ident in enumerate(idents) if ident.get("system") == system]
    if not mine:
        raise FhirInvalid([(f"{path}.identifier", f"needs an identifier with system "
                            f"{system} (the hospital's record number)")])
    value = idents[mine[0]].get("value")
    fields: dict[str, Any] = {"identifier": value}
    names = res.get("name") or []
    if names:
        n = names[0]
        text = n.get("text") or " ".join([*(n.get("given") or []), n.get("family") or ""])
        fields["name"] = text.strip() or None
    if res.get("gender") is not None:
        fields["sex"] = res["gender"]
    if res.get("birthDate") is not None:
        bd = str(res["birthDate"])
        if len(bd) != 10:
            raise FhirInvalid([(f"{path}.birthDate", "needs a full date YYYY-MM-DD")])
        fields["birth_date"] = bd
    try:
        return PatientData.model_validate(fields)
    except ValidationError as exc:
        where = {"identifier": f"{path}.identifier[{mine[0]}].value", "name": f"{path}.name[0]",
                 "sex": f"{path}.gender", "birth_date": f"{path}.birthDate"}
        raise FhirInvalid([(where.get(str(e["loc"][0]) if e["loc"] else "", path),
                            str(e["msg"]).removeprefix("Value error, "))
                           for e in exc.errors()]) from None


_BY_CODE = {code: key for key, (code, _, _) in INPUT_CODES.items()}
_NEC_BY_CODE = {code: key for key, (code, _, _) in NECROSIS_CODES.items()}


def _observation_inputs(res: dict[str, Any], path: str) -> tuple[HipInputs, str | None]:
    from fhir.resources.R4B.observation import Observation

    _validate(Observation, res, path)
    values: dict[str, Any] = {}
    necrosis: dict[str, Any] = {}
    where: dict[str, str] = {}
    for i, comp in enumerate(res.get("component") or []):
        cpath = f"{path}.component[{i}]"
        key = unit = None
        target = values
        for coding in (comp.get("code") or {}).get("coding") or []:
            sys_, code = coding.get("system"), coding.get("code")
            if sys_ == CODESYSTEM_URL and code in _BY_CODE:
                key = _BY_CODE[code]
                unit = INPUT_CODES[key][2]
            elif sys_ == CODESYSTEM_URL and code in _NEC_BY_CODE:
                key, unit, target = _NEC_BY_CODE[code], "deg", necrosis
            elif sys_ == LOINC and code == LOINC_BODY_WEIGHT[0]:
                key, unit = "weight_kg", "kg"
        if key is None:
            continue  # results and other codes are recomputed / not ours to read
        q = comp.get("valueQuantity")
        if not isinstance(q, dict) or "value" not in q:
            raise FhirInvalid([(f"{cpath}.value", "needs a valueQuantity")])
        if q.get("system") != UCUM or q.get("code") != unit:
            raise FhirInvalid([(f"{cpath}.valueQuantity", f"needs the UCUM unit '{unit}' "
                                f"(system {UCUM}, code {unit})")])
        if key in target:
            raise FhirInvalid([(cpath, "this quantity is given twice")])
        target[key] = q["value"]
        where[key] = f"{cpath}.valueQuantity.value"
    missing = [INPUT_CODES[k][0] for k in INPUT_CODES if k not in values]
    if missing:
        raise FhirInvalid([(f"{path}.component", "missing the component(s) "
                            + ", ".join(f"{CODESYSTEM_URL}|{c}" for c in missing))])
    if necrosis:
        values["necrosis"] = necrosis
        for k in necrosis:
            where[f"necrosis.{k}"] = where.pop(k)
    try:
        inputs = HipInputs.model_validate(values)
    except ValidationError as exc:
        issues = []
        for e in exc.errors():
            loc = ".".join(str(p) for p in e["loc"])
            issues.append((where.get(loc, f"{path}.component"),
                           str(e["msg"]).removeprefix("Value error, ")))
        raise FhirInvalid(issues) from None
    return inputs, _laterality(res.get("bodySite"))


def _laterality(site: Any) -> str | None:
    if not isinstance(site, dict):
        return None
    codes = [c.get("code") for c in site.get("coding") or [] if c.get("system") == SNOMED]
    for ext in site.get("extension") or []:
        if ext.get("url") == EXT_LATERALITY:
            codes += [c.get("code") for c in (ext.get("valueCodeableConcept") or {}).get(
                "coding") or [] if c.get("system") == SNOMED]
    for side, (code, _) in SCT_SIDE.items():
        if any(c == code or (isinstance(c, str) and c.endswith(f"={code}")) for c in codes):
            return side
    return None


def _apply_patient(session: Session, data: PatientData, side: str | None, *, user: User,
                   path: str) -> tuple[Patient, bool]:
    """Create the patient, or fill in what the record lacks (records are never changed
    otherwise: a differing value is refused)."""
    if side is not None:
        data = data.model_copy(update={"side": side})
    p = find_by_identifier(session, data.identifier, user)
    if p is None:
        return create_patient(session, data, user=user, channel="api", commit=False), True
    if p.is_deleted:
        raise FhirInvalid([(path, "the patient record is deleted; restore it first")], 409)
    changed = False
    names = {"name": "name[0]", "sex": "gender", "birth_date": "birthDate", "side": ""}
    for field, element in names.items():
        new, old = getattr(data, field), getattr(p, field)
        if new is None or new == old:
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
    p, created = _apply_patient(session, data, side, user=user, path=ppath)
    entries = [_entry(f"Patient/patient-{p.id}", "201 Created" if created else "200 OK")]
    if inputs is not None:
        a = analyses_service.create_analysis(session, inputs, user=user, patient_id=p.id,
                                             channel="api", commit=False)
        entries.append(_entry(f"Observation/analysis-{a.id}", "201 Created"))
    return entries

