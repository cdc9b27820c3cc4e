"""FHIR terminology of the HIPSTRESS profile: the code systems and units used, the
extensions, the codes of every input, result, criterion and reading, and the HIPSTRESS
CodeSystem resource that defines them."""

from __future__ import annotations

from typing import Any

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
