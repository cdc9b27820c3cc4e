"""FHIR R4B export and import over real HTTP (SQLite and PostgreSQL): the bundle of hip A
validates and holds its numbers; a superseded analysis and a necrosis say so; export →
import into a fresh database → export gives the same clinical content; a bundle we cannot
accept gets an OperationOutcome and stores nothing."""

from __future__ import annotations

import base64
import copy
import secrets
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from fhir.resources.R4B.bundle import Bundle
from fhir.resources.R4B.codesystem import CodeSystem

from app.services.fhir import CODESYSTEM_URL, EXT_SUPERSEDED_BY, LOINC, SNOMED
from tests.conftest import HIP_A, HIP_A_NECROSIS, LiveServer, running_server


@pytest.fixture(scope="module")
def fresh_server(backend: str, tmp_path_factory: pytest.TempPathFactory
                 ) -> Iterator[LiveServer]:
    """A second live server on its own, fresh database (the "other installation")."""
    with running_server(backend, tmp_path_factory.mktemp(f"fhir-{backend}")) as server:
        yield server


def _mrn() -> str:
    return f"FHIR-{secrets.token_hex(4)}"


def _analysis(c: httpx.Client, inputs: dict[str, Any], **patient: Any) -> tuple[int, int]:
    r = c.post("/api/v1/patients", json={"identifier": _mrn(), **patient})
    assert r.status_code == 201, r.text
    pid = r.json()["id"]
    r = c.post(f"/api/v1/patients/{pid}/analyses", json=inputs)
    assert r.status_code == 201, r.text
    return pid, r.json()["id"]


def _bundle(c: httpx.Client, aid: int) -> dict[str, Any]:
    r = c.get(f"/api/v1/analyses/{aid}/fhir")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("application/fhir+json")
    Bundle.model_validate(r.json())
    return r.json()


def _res(bundle: dict[str, Any], rtype: str) -> dict[str, Any]:
    found = [e["resource"] for e in bundle["entry"] if e["resource"]["resourceType"] == rtype]
    assert len(found) == 1, rtype
    return found[0]


def _components(obs: dict[str, Any]) -> dict[tuple[str, str], Any]:
    out = {}
    for comp in obs["component"]:
        coding = comp["code"]["coding"][0]
        value = comp.get("valueQuantity") or comp["valueCodeableConcept"]["coding"][0]
        out[(coding["system"], coding["code"])] = value
    return out


def _cs(code: str) -> tuple[str, str]:
    return (CODESYSTEM_URL, code)


def test_codesystem_is_public_and_has_every_code(live_server: LiveServer) -> None:
    r = httpx.get(live_server.url + "/fhir/CodeSystem/hipstress")
    assert r.status_code == 200
    cs = CodeSystem.model_validate(r.json())
    assert cs.url == CODESYSTEM_URL
    codes = {c.code for c in cs.concept}
    with live_server.api() as c:
        _, aid = _analysis(c, HIP_A_NECROSIS, side="right")
        obs = _res(_bundle(c, aid), "Observation")
    used = {code for system, code in _components(obs) if system == CODESYSTEM_URL}
    used |= {v["code"] for (s, _), v in _components(obs).items()
             if v.get("system") == CODESYSTEM_URL}
    assert used <= codes and len(used) > 20


def test_bundle_of_hip_a(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid, aid = _analysis(c, HIP_A, name="Ana Novak", sex="female",
                             birth_date="1961-04-05", side="left", notes="private note")
        b = _bundle(c, aid)
    assert b["type"] == "collection"
    patient = _res(b, "Patient")
    assert patient["identifier"][0]["system"] == "urn:hipstress:patient-identifier"
    assert patient["gender"] == "female" and patient["birthDate"] == "1961-04-05"
    assert "private note" not in str(patient)
    obs = _res(b, "Observation")
    assert obs["status"] == "final" and "derivedFrom" not in obs
    comp = _components(obs)
    assert comp[_cs("interhip-distance")] == {"value": 199.1, "unit": "mm",
                                              "system": "http://unitsofmeasure.org",
                                              "code": "mm"}
    assert comp[_cs("centre-edge-angle")]["code"] == "deg"
    assert comp[(LOINC, "29463-7")]["value"] == 70.0 and comp[(LOINC, "29463-7")]["code"] == "kg"
    assert comp[_cs("resultant-force-bw")]["value"] == pytest.approx(2.77, abs=0.005)
    assert comp[_cs("resultant-force-bw")]["code"] == "1"
    assert comp[_cs("peak-stress")]["value"] == pytest.approx(2.46, abs=0.005)
    assert comp[_cs("peak-stress")]["code"] == "MPa"
    assert comp[_cs("peak-stress-bw")]["code"] == "/m2"
    assert comp[_cs("stress-gradient-bw")]["code"] == "/m3"
    assert comp[_cs("body-weight-force")]["code"] == "N"
    assert comp[_cs("reading")]["code"] == "at_risk"
    assert comp[_cs("criterion-peak-stress")]["code"] == "at_risk"
    assert comp[_cs("criterion-centre-edge-angle")]["code"] == "normal"
    site = obs["bodySite"]
    assert {"system": SNOMED, "code": "24136001", "display": "Hip joint structure"} in \
        site["coding"]
    assert site["extension"][0]["valueCodeableConcept"]["coding"][0]["code"] == "7771000"
    assert "hipstress-models" in obs["method"]["text"]
    report = _res(b, "DiagnosticReport")
    assert report["result"][0]["reference"] == next(
        e["fullUrl"] for e in b["entry"] if e["resource"]["resourceType"] == "Observation")
    assert report["conclusionCode"][0]["coding"][0]["code"] == "at_risk"
    assert "At risk" in report["conclusion"]
    form = report["presentedForm"][0]
    assert form["contentType"] == "application/pdf"
    assert base64.b64decode(form["data"]).startswith(b"%PDF")


def test_superseded_and_necrosis(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid, old = _analysis(c, HIP_A_NECROSIS, side="right")
        r = c.post(f"/api/v1/patients/{pid}/analyses", json={**HIP_A, "previous_id": old})
        assert r.status_code == 201
        new = r.json()["id"]
        b_old, b_new = _bundle(c, old), _bundle(c, new)
    o_old, o_new = _res(b_old, "Observation"), _res(b_new, "Observation")
    assert o_old["status"] == "final"
    ext = [e for e in o_old["extension"] if e["url"] == EXT_SUPERSEDED_BY]
    assert ext[0]["valueReference"]["reference"] == f"Observation/analysis-{new}"
    assert any(f"Superseded by analysis {new}" in n["text"] for n in o_old["note"])
    assert f"Superseded by analysis {new}" in _res(b_old, "DiagnosticReport")["conclusion"]
    assert o_new["derivedFrom"][0]["reference"] == f"Observation/analysis-{old}"
    assert "extension" not in o_new
    # The necrosis: the reading and the headline are the necrotic head's, the intact beside.
    comp = _components(o_old)
    assert comp[_cs("peak-stress")]["value"] == pytest.approx(5.34, abs=0.01)
    assert comp[_cs("peak-stress-intact")]["value"] == pytest.approx(2.46, abs=0.01)
    assert comp[_cs("necrosis-size")]["value"] == 28.0
    assert any("necrotic head" in n["text"] for n in o_old["note"])
    assert "necrotic femoral head" in _res(b_old, "DiagnosticReport")["conclusion"]
    assert o_old["bodySite"]["extension"][0]["valueCodeableConcept"]["coding"][0][
        "code"] == "24028007"


def test_researcher_bundle_has_no_patient(live_server: LiveServer) -> None:
    with live_server.api("researcher") as c:
        r = c.post("/api/v1/analyses", json=HIP_A)
        assert r.status_code == 201
        b = _bundle(c, r.json()["id"])
    assert [e["resource"]["resourceType"] for e in b["entry"]] == ["Observation",
                                                                  "DiagnosticReport"]
    with httpx.Client(base_url=live_server.url) as anon:
        assert anon.get(f"/api/v1/analyses/{r.json()['id']}/fhir").status_code == 401


def _transaction(bundle: dict[str, Any]) -> dict[str, Any]:
    """A collection bundle as a transaction (Patient and Observation)."""
    entries = []
    for e in bundle["entry"]:
        rt = e["resource"]["resourceType"]
        if rt in ("Patient", "Observation"):
            entries.append({**e, "request": {"method": "POST", "url": rt}})
    return {"resourceType": "Bundle", "type": "transaction", "entry": entries}


def _clinical(bundle: dict[str, Any]) -> dict[str, Any]:
    """What must survive a round trip: patient data, inputs, results, reading, site."""
    p = _res(bundle, "Patient")
    obs = _res(bundle, "Observation")
    rep = _res(bundle, "DiagnosticReport")
    return {"patient": {k: p.get(k) for k in ("identifier", "name", "gender", "birthDate")},
            "components": obs["component"], "bodySite": obs["bodySite"],
            "method": obs["method"], "code": obs["code"], "note": obs["note"],
            "conclusion": rep["conclusion"], "conclusionCode": rep["conclusionCode"]}


def _counts(server: LiveServer) -> tuple[int, int]:
    with server.api("admin") as c:
        return (c.get("/api/v1/patients", params={"limit": 1}).json()["total"],
                c.get("/api/v1/analyses", params={"limit": 1}).json()["total"])


def test_round_trip_into_fresh_database(live_server: LiveServer,
                                        fresh_server: LiveServer) -> None:
    with live_server.api() as c:
        _, aid = _analysis(c, HIP_A_NECROSIS, name="Žiga Šimenc", sex="male",
                           birth_date="1950-02-03", side="right")
        first = _bundle(c, aid)
    with fresh_server.api() as c:
        r = c.post("/api/v1/fhir", json=_transaction(first),
                   headers={"Content-Type": "application/fhir+json"})
        assert r.status_code == 200, r.text
        resp = Bundle.model_validate(r.json())
        assert resp.type == "transaction-response"
        locs = [e.response.location for e in resp.entry]
        assert locs[0].startswith("Patient/patient-") and locs[1].startswith(
            "Observation/analysis-")
        assert all(e.response.status == "201 Created" for e in resp.entry)
        again = _bundle(c, int(locs[1].rsplit("-", 1)[1]))
    assert _clinical(again) == _clinical(first)


def test_import_patient_then_complete_it(fresh_server: LiveServer) -> None:
    mrn = _mrn()
    ident = [{"system": "urn:hipstress:patient-identifier", "value": mrn}]
    with fresh_server.api() as c:
        r = c.post("/api/v1/fhir", json={"resourceType": "Patient", "identifier": ident})
        assert r.status_code == 200, r.text
        assert r.json()["entry"][0]["response"]["status"] == "201 Created"
        pid = int(r.json()["entry"][0]["response"]["location"].rsplit("-", 1)[1])
        r = c.post("/api/v1/fhir", json={"resourceType": "Patient", "identifier": ident,
                                         "gender": "female"})
        assert r.json()["entry"][0]["response"]["status"] == "200 OK"
        assert c.get(f"/api/v1/patients/{pid}").json()["sex"] == "female"
        r = c.post("/api/v1/fhir", json={"resourceType": "Patient", "identifier": ident,
                                         "gender": "male"})
        assert r.status_code == 409
        assert r.json()["issue"][0]["expression"] == ["Patient.gender"]
        assert c.get(f"/api/v1/patients/{pid}").json()["sex"] == "female"


def _bad(valid: dict[str, Any]) -> list[tuple[dict[str, Any], str, str]]:
    """(bundle, expected expression, part of the message)."""
    cases = []
    b = copy.deepcopy(valid)
    obs = next(e["resource"] for e in b["entry"] if e["resource"]["resourceType"] ==
               "Observation")
    i = next(i for i, comp in enumerate(obs["component"])
             if comp["code"]["coding"][0]["code"] == "femoral-head-radius")
    obs["component"][i]["valueQuantity"]["value"] = 900.0
    cases.append((b, f"Bundle.entry[1].resource.component[{i}].valueQuantity.value",
                  "femoral head radius"))
    b = copy.deepcopy(valid)
    b["entry"][1]["resource"]["component"][i]["valueQuantity"]["value"] = 10**400
    cases.append((b, f"Bundle.entry[1].resource.component[{i}].valueQuantity.value",
                  "finite number"))  # no float holds 400 digits: a 422, not a 500
    b = copy.deepcopy(valid)
    obs = b["entry"][1]["resource"]
    obs["component"][i]["valueQuantity"]["code"] = "cm"
    cases.append((b, f"Bundle.entry[1].resource.component[{i}].valueQuantity", "mm"))
    b = copy.deepcopy(valid)
    b["entry"][1]["resource"]["component"].pop(0)
    cases.append((b, "Bundle.entry[1].resource.component", "interhip-distance"))
    b = copy.deepcopy(valid)
    del b["entry"][1]["resource"]["status"]
    cases.append((b, "Bundle.entry[1].resource.status", ""))
    b = copy.deepcopy(valid)
    b["type"] = "collection"
    cases.append((b, "Bundle.type", "transaction"))
    b = copy.deepcopy(valid)
    b["entry"][0]["resource"]["identifier"][0]["system"] = "urn:other"
    cases.append((b, "Bundle.entry[0].resource.identifier", "system"))
    return cases


def test_malformed_bundles_get_operation_outcome_and_store_nothing(
        live_server: LiveServer, fresh_server: LiveServer) -> None:
    with live_server.api() as c:
        _, aid = _analysis(c, HIP_A, side="left")
        valid = _transaction(_bundle(c, aid))
    valid["entry"][0]["resource"]["identifier"][0]["value"] = _mrn()
    assert [e["resource"]["resourceType"] for e in valid["entry"]] == ["Patient",
                                                                      "Observation"]
    before = _counts(fresh_server)
    with fresh_server.api() as c:
        for body, expr, msg in _bad(valid):
            r = c.post("/api/v1/fhir", json=body)
            assert r.status_code == 422, (expr, r.text)
            assert r.headers["content-type"].startswith("application/fhir+json")
            out = r.json()
            assert out["resourceType"] == "OperationOutcome"
            assert any(expr in iss["expression"] and msg in iss["diagnostics"]
                       for iss in out["issue"]), (expr, out)
        r = c.post("/api/v1/fhir", content=b"{not json")
        assert r.status_code == 422 and r.json()["resourceType"] == "OperationOutcome"
        r = c.post("/api/v1/fhir", json={"resourceType": "Observation"})
        assert r.status_code == 422 and r.json()["issue"][0]["expression"] == ["resourceType"]
    assert _counts(fresh_server) == before
    with fresh_server.api("researcher") as c:
        r = c.post("/api/v1/fhir", json=valid)
        assert r.status_code == 403 and r.json()["resourceType"] == "OperationOutcome"
    assert _counts(fresh_server) == before
