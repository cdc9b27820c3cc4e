"""Reading incoming FHIR resources: :class:`FhirInvalid` and its OperationOutcome,
validation by the R4B models with FHIRPath locations, the patient data of a Patient and
the hip inputs and laterality of an Observation."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from app.schemas.inputs import HipInputs
from app.services.errors import DomainError
from app.services.fhir.codes import (
    CODESYSTEM_URL,
    EXT_LATERALITY,
    INPUT_CODES,
    LOINC,
    LOINC_BODY_WEIGHT,
    NECROSIS_CODES,
    SCT_SIDE,
    SNOMED,
    UCUM,
)
from app.services.patients import PatientData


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
