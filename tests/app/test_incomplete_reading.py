"""Issue 19 items 3 and 4 over real HTTP and the CLI: a hip the contact-stress model
cannot describe (hip A with ϑCE −10°, the force beyond the rim; −6°, a weight-bearing
area below 10°) is computed, stored and shown with its force, the centre-edge criterion
and the stress criteria "not evaluated" with the reason; every surface (result page,
report, PDF, JSON/CSV, FHIR, lists, viewer) copes with the missing stress; the graded
reading shows every flag, each value against its threshold and the normal range."""

from __future__ import annotations

import csv
import io
import json
import os
import re
import secrets
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from pypdf import PdfReader

from tests.conftest import HIP_A, LiveServer, csrf_from

ROOT = Path(__file__).resolve().parents[2]
SEVERE = {**HIP_A, "ce_deg": -10.0}  # ϑCE + ϑR = −2.67°: the force points beyond the rim
NARROW = {**HIP_A, "ce_deg": -6.0}  # ϑ_F = 4.0°, below the 10° limit
GARBLED = "validity. outside"


def _plain(html: str) -> str:
    """Page text with the typeset subscripts joined (ϑ<sub>CE</sub> → ϑCE)."""
    return re.sub(r"</?sub>", "", html).replace("p_max", "pmax")


def _check_incomplete(res: dict[str, Any], reason: str, ce_deg: float = -10.0) -> None:
    """Force given, stress null with the reason, CE dysplastic, the rest not evaluated."""
    assert res["force"]["R_bw"] == pytest.approx(2.772, abs=0.01)
    assert res["force"]["theta_R_deg"] == pytest.approx(7.33, abs=0.01)
    s = res["stress"]
    assert s["valid"] is False and s["reason"] == reason
    for k in ("pmax_bw", "pmax_mpa", "gradient_index_bw", "pole_theta_deg",
              "functional_angle_deg", "p0_bw", "pole_vector"):
        assert s[k] is None, k  # never a made-up number
    c = res["classification"]
    assert c["complete"] is False and c["overall"] == "incomplete"
    assert c["evaluated_overall"] == "dysplastic"
    assert c["headline"] == "dysplastic — peak stress and stress gradient not evaluable"
    crit = {k["name"]: k for k in c["criteria"]}
    assert crit["centre_edge_angle"]["category"] == "dysplastic"
    assert crit["centre_edge_angle"]["value"] == pytest.approx(ce_deg)
    assert crit["centre_edge_angle"]["normal_range"] == "ϑCE ≥ 25°"
    for name in ("peak_stress", "stress_gradient"):
        k = crit[name]
        assert k["category"] == "not_evaluated" and k["value"] is None
        assert "contact-stress model cannot describe this hip" in k["reason"]
        assert GARBLED not in k["reason"].lower()


def test_compute_and_store_a_hip_beyond_the_stress_model(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=SEVERE)
        assert r.status_code == 200, r.text
        _check_incomplete(r.json()["results"], "force_outside_acetabulum")
        r = c.post("/api/v1/compute", json=NARROW)
        assert r.status_code == 200, r.text
        _check_incomplete(r.json()["results"], "weight_bearing_area_too_small", -6.0)
        assert "ϑ_F = 4.00°" in r.json()["results"]["stress"]["message"]
        # Out of its range is still refused.
        assert c.post("/api/v1/compute", json={**HIP_A, "ce_deg": -31}).status_code == 422
        pid = c.post("/api/v1/patients",
                     json={"identifier": f"MRN-{secrets.token_hex(4)}"}).json()["id"]
        r = c.post(f"/api/v1/patients/{pid}/analyses", json=SEVERE)
        assert r.status_code == 201, r.text
        a = r.json()
        _check_incomplete(a["results"], "force_outside_acetabulum")
        assert a["summary"]["complete"] is False and a["summary"]["pmax_bw"] is None
        assert a["summary"]["headline"].startswith("dysplastic — peak stress")
        got = c.get(f"/api/v1/analyses/{a['id']}").json()
        assert got["results"] == a["results"]
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == 1
        bundle = c.get(f"/api/v1/analyses/{a['id']}/fhir")
        assert bundle.status_code == 200, bundle.text
        obs = next(e["resource"] for e in bundle.json()["entry"]
                   if e["resource"]["resourceType"] == "Observation")
        codes = {cd["code"] for comp in obs["component"] for cd in comp["code"]["coding"]}
        assert "resultant-force-bw" in codes  # the force is given
        assert not codes & {"peak-stress", "peak-stress-bw", "stress-gradient-bw"}
        crit = {comp["code"]["coding"][0]["code"]: comp.get("valueCodeableConcept")
                for comp in obs["component"]}
        assert crit["criterion-centre-edge-angle"]["coding"][0]["code"] == "dysplastic"
        assert crit["criterion-peak-stress"]["text"].startswith("Not evaluated: the contact")
        text = json.dumps(bundle.json(), ensure_ascii=False)
        assert "dysplastic — peak stress and stress gradient not evaluable" in text
        pdf = c.get(f"/api/v1/analyses/{a['id']}/report.pdf")
        assert pdf.status_code == 200, pdf.text
        ptext = " ".join(" ".join((p.extract_text() or "").split())
                         for p in PdfReader(io.BytesIO(pdf.content)).pages)
        assert "not evaluable" in ptext and "2.77" in ptext
        assert "cannot describe this hip" in ptext


def test_pages_report_exports_and_form(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/analyses/new").text)
        data = {k: str(v) for k, v in SEVERE.items()}
        data.update({"identifier": f"MRN-{secrets.token_hex(4)}", "csrf_token": token})
        r = c.post("/analyses/new", data=data)
        assert r.status_code == 303, r.text[:2000]
        url = r.headers["location"]
        aid = int(url.rsplit("/", 1)[1])
        page = c.get(url)
        assert page.status_code == 200
        html = _plain(page.text)
        assert "dysplastic — peak stress and stress gradient not evaluable" in html
        assert 'id="reading-incomplete"' in html
        assert "cannot describe this hip" in html
        assert "ϑCE −10.0° is 30.0° below the 20° threshold" in html
        assert GARBLED not in html.lower()
        assert "nan" not in html.replace("nano", "").lower().split("<script")[0]
        report = c.get(f"/analyses/{aid}/report")
        assert report.status_code == 200
        assert "not evaluable" in report.text and "cannot describe this hip" in report.text
        assert GARBLED not in report.text.lower()
        pdf = c.get(f"/analyses/{aid}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        saved = json.loads(c.get(f"/analyses/{aid}/export.json").text)
        assert saved["results"]["stress"]["pmax_bw"] is None
        assert saved["results"]["classification"]["complete"] is False
        rows = list(csv.reader(io.StringIO(c.get(f"/analyses/{aid}/export.csv").text)))
        table = {row[0]: row[1] for row in rows[1:]}
        assert table["results.stress.pmax_bw"] == ""
        assert table["results.stress.valid"] == "False"
        assert table["results.classification.complete"] == "False"
        listing = c.get("/analyses")
        assert listing.status_code == 200 and f'href="/analyses/{aid}"' in listing.text
        patient = c.get(f"/patients/{saved['patient_id']}")
        assert patient.status_code == 200 and f'href="/analyses/{aid}"' in patient.text
        # No stress, no 3D map: the page says why, the viewer's pages answer 404.
        assert 'id="viewer-none"' in html and 'id="viewer-frame"' not in html
        assert 'id="drawing-none"' in html
        for path in ("", "/preview.png", "/scene.viser"):
            assert c.get(f"/viewer/analyses/{aid}{path}").status_code == 404, path


def test_saved_files_of_an_incomplete_analysis_import_back(live_server: LiveServer) -> None:
    # JSON and CSV of an analysis without stress import as what they are: nothing made up.
    with live_server.api() as c:
        for fmt in ("json", "csv"):  # one analysis each (a file imports once)
            pid = c.post("/api/v1/patients",
                         json={"identifier": f"MRN-{secrets.token_hex(4)}"}).json()["id"]
            aid = c.post(f"/api/v1/patients/{pid}/analyses", json=NARROW).json()["id"]
            saved = c.get(f"/api/v1/analyses/{aid}").json()
            with live_server.browser_client() as b:
                body = b.get(f"/analyses/{aid}/export.{fmt}").text
            ctype = "text/csv" if fmt == "csv" else "application/json"
            r = c.post("/api/v1/analyses/import", content=body.encode(),
                       headers={"Content-Type": ctype})
            assert r.status_code in (200, 201), (fmt, r.status_code, r.text[:500])
            back = r.json()
            back = back.get("analysis", back)
            assert back["results"]["stress"]["pmax_bw"] is None, fmt
            assert back["results"]["classification"]["complete"] is False, fmt
            assert back["results"]["force"]["R_bw"] == saved["results"]["force"]["R_bw"]


def test_graded_reading_of_hip_a(live_server: LiveServer) -> None:
    # ϑCE 15°: dysplastic by ϑCE and G_p, and at risk by p_max: all three flags shown.
    with live_server.api() as c:
        res = c.post("/api/v1/compute", json={**HIP_A, "ce_deg": 15.0}).json()["results"]
    cl = res["classification"]
    assert cl["complete"] is True and cl["overall"] == "at_risk"
    assert cl["flags"] == ["at_risk", "dysplastic"]
    assert cl["headline"] == "at risk · dysplastic"
    crit = {k["name"]: k for k in cl["criteria"]}
    p = crit["peak_stress"]
    ratio = res["stress"]["pmax_mpa"] / 2.0
    assert p["ratio"] == pytest.approx(ratio)
    assert p["against"] == (f"p_max {res['stress']['pmax_mpa']:.2f} MPa = {ratio:.1f} × "
                            "the 2 MPa threshold")
    assert p["normal_range"] == "p_max ≤ 2 MPa"
    assert crit["stress_gradient"]["normal_range"] == "G_p/W_B ≤ 0"
    with live_server.browser_client() as b:
        token = csrf_from(b.get("/analyses/new").text)
        data = {k: str(v) for k, v in {**HIP_A, "ce_deg": 15.0}.items()}
        data.update({"identifier": f"MRN-{secrets.token_hex(4)}", "csrf_token": token})
        r = b.post("/analyses/new", data=data)
        assert r.status_code == 303
        html = _plain(b.get(r.headers["location"]).text)
        aid = int(r.headers["location"].rsplit("/", 1)[1])
        report = _plain(b.get(f"/analyses/{aid}/report").text)
        pdf = b.get(f"/analyses/{aid}/report.pdf").content
    ptext = " ".join(" ".join((pg.extract_text() or "").split())
                     for pg in PdfReader(io.BytesIO(pdf)).pages)
    against = p["against"].replace("p_max", "pmax")
    for text in (html, report, ptext):
        assert "at risk · dysplastic" in text
        assert against in text.replace("p max", "pmax")
        assert "pmax ≤ 2 MPa" in text.replace("p max", "pmax")  # the normal range
        assert "ϑCE ≥ 25°" in text


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "app.cli", *args], capture_output=True,
                          text=True, env=env, cwd=ROOT, timeout=120)


def _hip_args(hip: dict[str, Any]) -> list[str]:
    return [a for k, v in hip.items() for a in (f"--{k.replace('_', '-')}", str(v))]


def test_cli_analyse_json_exit_0_with_an_incomplete_reading() -> None:
    p = _cli("analyse", *_hip_args(SEVERE), "--json")
    assert p.returncode == 0, p.stderr
    _check_incomplete(json.loads(p.stdout), "force_outside_acetabulum")
    text = _cli("analyse", *_hip_args(SEVERE))
    assert text.returncode == 0
    assert "dysplastic — peak stress and stress gradient not evaluable" in text.stdout
    assert "stress: not computed" in text.stdout and "nan" not in text.stdout
    # Only inputs outside their ranges exit 2.
    bad = _cli("analyse", *_hip_args({**HIP_A, "ce_deg": -31}), "--json")
    assert bad.returncode == 2
    assert json.loads(bad.stdout)["error"]["field"] == "ce_deg"


def test_help_shows_the_registry_of_normal_ranges(live_server: LiveServer) -> None:
    from hipmodel.indices import RULES

    with live_server.browser_client() as c:
        html = c.get("/help").text
    for rule in RULES.values():
        assert rule.normal_range.replace("_", "") in html.replace("<sub>", "").replace(
            "</sub>", "").replace("_", ""), rule.name


def test_batch_of_the_library_and_http_agree_on_validity() -> None:
    # The same hip in the library's batch: not valid, the reason of the API's stress.
    import numpy as np

    from hipmodel import analyse_batch

    mm = 1e-3
    b = analyse_batch(*(np.array([SEVERE[k] * mm]) for k in ("l_mm", "c_mm", "h_mm",
                                                             "z_mm", "x_mm", "r_mm")),
                      np.radians([SEVERE["ce_deg"]]))
    assert not b.stress.valid[0] and b.stress.reason[0] == "force_outside_acetabulum"


def test_records_stored_before_the_graded_reading_get_it_from_their_own_reading() -> None:
    # A 1.1 record without flags/headline/against/normal_range: added from its stored
    # criteria, its categories and numbers unchanged.
    from app.schemas.inputs import HipInputs
    from app.services.compute import compute
    from app.services.readings import current_results, summary

    inputs = {**HIP_A, "ce_deg": 15.0}
    new = compute(HipInputs(**inputs))
    old = json.loads(json.dumps(new))
    for key in ("flags", "headline"):
        del old["classification"][key]
    for k in old["classification"]["criteria"]:
        for key in ("flags", "ratio", "against", "normal_range"):
            del k[key]
    again = current_results(inputs, old)
    assert again["classification"] == new["classification"]
    assert again["stress"] == new["stress"]
    assert summary(again)["headline"] == "at risk · dysplastic"
