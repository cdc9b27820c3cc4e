"""Issue 8: one complete reading for every hip, the necrotic head as the patient's state,
and corrections visible — through the CLI, the REST API, the form, lists, report and PDF
(real HTTP against ``hipstress serve``, SQLite and PostgreSQL)."""

from __future__ import annotations

import csv
import io
import json
import secrets
import subprocess
import sys

import pytest
from pypdf import PdfReader

from tests.conftest import HIP_A, HIP_A_NECROSIS, LiveServer, csrf_from

CRITERIA = ["centre_edge_angle", "stress_gradient", "peak_stress"]
CLI_HIP_A = ["--l-mm", "199.1", "--c-mm", "60.9", "--h-mm", "143.1", "--z-mm", "60.6",
             "--x-mm", "17.4", "--r-mm", "22.5", "--ce-deg", "32"]


def _by_name(classification: dict) -> dict:
    return {c["name"]: c for c in classification["criteria"]}


def _check_hip_a_reading(c: dict, *, weight: bool) -> None:
    assert c["overall"] == "at_risk" and c["complete"] is True and c["basis"] == "intact"
    assert [k["name"] for k in c["criteria"]] == CRITERIA
    peak = _by_name(c)["peak_stress"]
    assert peak["category"] == "at_risk"
    if weight:
        assert (peak["basis"], peak["unit"], peak["threshold"]) == ("absolute", "MPa", 2.0)
        assert peak["value"] == pytest.approx(2.46, abs=0.01)
    else:
        assert (peak["basis"], peak["unit"]) == ("normalised", "m^-2")
        assert peak["threshold"] == 2912.5 and "2912.5" in peak["rule"]
        assert peak["value"] == pytest.approx(3582, abs=1)
    assert "Daniel 2004" in peak["explanation"]
    assert "does not replace" in c["note"]


@pytest.mark.parametrize("weight", [False, True])
def test_hip_a_cli_reading_complete_with_and_without_mass(weight: bool) -> None:
    args = [*CLI_HIP_A, *(["--weight-kg", "70"] if weight else []), "--json"]
    p = subprocess.run([sys.executable, "-m", "app.cli", "analyse", *args],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    _check_hip_a_reading(json.loads(p.stdout)["classification"], weight=weight)


def test_hip_a_api_and_form_reading_complete(live_server: LiveServer) -> None:
    with live_server.api() as c:
        for weight in (False, True):
            body = HIP_A if weight else {k: v for k, v in HIP_A.items() if k != "weight_kg"}
            r = c.post("/api/v1/compute", json=body)
            assert r.status_code == 200, r.text
            _check_hip_a_reading(r.json()["results"]["classification"], weight=weight)
    with live_server.browser_client() as b:
        token = csrf_from(b.get("/analyses/new").text)
        data = {k: str(v) for k, v in HIP_A.items() if k != "weight_kg"}
        r = b.post("/analyses/new", data={**data, "csrf_token": token})
        assert r.status_code == 303
        page = b.get(r.headers["location"]).text
        assert 'id="reading-overall">at risk<' in page
        for name in CRITERIA:
            assert f'data-criterion="{name}"' in page
        assert "2912.5 m⁻²" in page and "no body mass" in page
        assert 'id="disclaimer"' in page


def test_necrosis_is_the_patients_state_everywhere(live_server: LiveServer) -> None:
    mrn = f"NEC-{secrets.token_hex(4)}"
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn}).json()["id"]
        r = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A_NECROSIS)
        assert r.status_code == 201, r.text
        a = r.json()
        res = a["results"]
        cls = res["classification"]
        assert cls["basis"] == "necrosis" and cls["overall"] == "at_risk"
        peak = _by_name(cls)["peak_stress"]
        necrotic_mpa = res["necrosis_stress"]["pmax_mpa"]
        assert peak["value"] == pytest.approx(necrotic_mpa) and necrotic_mpa > 5.3
        intact = res["classification_intact"]
        assert intact["basis"] == "intact"
        assert _by_name(intact)["peak_stress"]["value"] == pytest.approx(2.46, abs=0.01)
        # the REST list: the necrotic values as the patient's, the intact beside
        listed = c.get(f"/api/v1/patients/{pid}/analyses").json()["items"][0]["summary"]
        assert listed["basis"] == "necrosis"
        assert listed["pmax_mpa"] == pytest.approx(necrotic_mpa)
        assert listed["intact"]["pmax_mpa"] == pytest.approx(2.46, abs=0.01)
        pdf = c.get(f"/api/v1/analyses/{a['id']}/report.pdf").content
    text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf)).pages)
    assert "necrotic head" in text.lower() and "5.34" in text and "7781" in text
    with live_server.browser_client() as b:
        for path in ("/analyses", f"/patients/{pid}"):
            html = b.get(path).text
            row = html[html.index(f'href="/analyses/{a["id"]}"'):]
            row = row[:row.index("</tr>")]
            assert "7781" in row and "necrotic" in row and "intact 3582" in row, path
        page = b.get(f"/analyses/{a['id']}").text
        head = page[page.index('id="headline"'):]
        head = head[:head.index("</p>")]
        assert head.index("necrotic head") < head.index("intact head")
        assert "5.34" in head and 'data-basis="necrosis"' in page
        rows = list(csv.reader(io.StringIO(b.get(f"/analyses/{a['id']}/export.csv").text)))
        table = {r[0]: r[1] for r in rows[1:]}
        assert table["summary.basis"] == "necrosis"
        assert float(table["summary.pmax_mpa"]) == pytest.approx(necrotic_mpa)
        assert table["results.classification.basis"] == "necrosis"


def test_necrosis_outside_validity_is_not_the_intact_reading(live_server: LiveServer) -> None:
    beyond_rim = {**HIP_A, "necrosis": {"theta_deg": 20.0, "phi_deg": 180.0,
                                        "size_deg": 25.0}}
    with live_server.api() as c:
        r = c.post("/api/v1/analyses", json=beyond_rim)
        assert r.status_code == 201, r.text
        a = r.json()
    cls = a["results"]["classification"]
    assert cls["basis"] == "necrosis" and cls["overall"] == "incomplete"
    assert cls["complete"] is False
    not_eval = [k for k in cls["criteria"] if k["category"] == "not_evaluated"]
    assert {k["name"] for k in not_eval} == {"stress_gradient", "peak_stress"}
    assert all("necrotic head could not be evaluated" in k["reason"] for k in not_eval)
    assert a["summary"]["pmax_bw"] is None and a["summary"]["intact"]["pmax_bw"] > 3000
    assert a["results"]["classification_intact"]["overall"] == "at_risk"
    with live_server.browser_client("admin", "admin-password-1") as b:
        page = b.get(f"/analyses/{a['id']}").text
    assert 'id="reading-incomplete"' in page and "necrotic head not evaluated" in page


def test_correction_supersedes_everywhere(live_server: LiveServer) -> None:
    mrn = f"SUP-{secrets.token_hex(4)}"
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn}).json()["id"]
        old = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()
        assert old["superseded_by"] is None
        pdf_before = c.get(f"/api/v1/analyses/{old['id']}/report.pdf").content  # cached
        new = c.post(f"/api/v1/patients/{pid}/analyses",
                     json={**HIP_A, "ce_deg": 30.0, "previous_id": old["id"]}).json()
        assert c.get(f"/api/v1/analyses/{old['id']}").json()["superseded_by"] == new["id"]
        assert new["superseded_by"] is None and new["previous_id"] == old["id"]
        # lists: current first, superseded marked; current_only leaves it out
        items = c.get(f"/api/v1/patients/{pid}/analyses").json()["items"]
        assert [(x["id"], x["superseded_by"]) for x in items] == [
            (new["id"], None), (old["id"], new["id"])]
        only = c.get(f"/api/v1/patients/{pid}/analyses", params={"current_only": "true"})
        assert [x["id"] for x in only.json()["items"]] == [new["id"]]
        listed = c.get("/api/v1/analyses", params={"limit": 100}).json()["items"]
        assert {x["id"]: x["superseded_by"] for x in listed}[old["id"]] == new["id"]
        pdf_old = c.get(f"/api/v1/analyses/{old['id']}/report.pdf").content
        pdf_new = c.get(f"/api/v1/analyses/{new['id']}/report.pdf").content
    assert "Superseded" not in "".join(p.extract_text()
                                       for p in PdfReader(io.BytesIO(pdf_before)).pages)
    pages = [p.extract_text() for p in PdfReader(io.BytesIO(pdf_old)).pages]
    assert all(f"SUPERSEDED by analysis #{new['id']}" in t for t in pages)  # every page
    assert f"Superseded by analysis #{new['id']} of" in pages[0]
    text_new = " ".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf_new)).pages)
    assert f"corrects analysis #{old['id']}" in text_new
    assert "32.0 → 30.0" in text_new  # the input that changed
    with live_server.browser_client() as b:
        page = b.get(f"/analyses/{old['id']}").text
        assert 'id="superseded-banner"' in page and f"#{new['id']}" in page
        report = b.get(f"/analyses/{old['id']}/report").text
        assert 'id="superseded-banner"' in report
        saved = json.loads(b.get(f"/analyses/{old['id']}/export.json").text)
        assert saved["superseded_by"] == new["id"]
        patient = b.get(f"/patients/{pid}").text
        assert f'href="/analyses/{new["id"]}"' in patient
        assert f'href="/analyses/{old["id"]}"' not in patient  # current only by default
        patient_all = b.get(f"/patients/{pid}?all=true").text
        assert patient_all.index(f'href="/analyses/{new["id"]}"') < patient_all.index(
            f'href="/analyses/{old["id"]}"')
        assert f"superseded by #{new['id']}" in patient_all


def test_stored_reading_of_an_older_version_is_rederived(live_server: LiveServer) -> None:
    """A record stored before the reading was complete (no peak criterion without body
    mass, "normal") is read today with every criterion, and says so."""
    from app.core.db import Database
    from app.models import Analysis, User
    from app.schemas.inputs import HipInputs
    from app.services.compute import compute

    body = {k: v for k, v in HIP_A.items() if k != "weight_kg"}
    results = compute(HipInputs(**body))
    results["classification"] = {"overall": "normal", "criteria": [
        {"name": "centre_edge_angle", "value": 32.0, "unit": "deg", "category": "normal",
         "rule": "old"},
        {"name": "stress_gradient", "value": -4.2e4, "unit": "m^-3", "category": "normal",
         "rule": "old"}]}
    results["model_version"] = "hipstress-models 1.0.0"
    del results["classification_intact"]
    db = Database(live_server.database_url)
    with db.session() as s:
        admin = s.query(User).filter_by(username="admin").one()
        a = Analysis(inputs=body, results=results, model_version="hipstress-models 1.0.0",
                     created_by=admin.id)
        s.add(a)
        s.commit()
        aid = a.id
    db.dispose()
    with live_server.api("admin") as c:
        got = c.get(f"/api/v1/analyses/{aid}").json()
    cls = got["results"]["classification"]
    assert cls["overall"] == "at_risk" and [k["name"] for k in cls["criteria"]] == CRITERIA
    assert "hipstress-models 1.0.0" in cls["rederived"]
    for key, value in results["stress"].items():  # the numbers are the stored ones
        assert got["results"]["stress"][key] == value
