"""The side is a property of each analysis (issue 19, items 1 and 2), over real HTTP
(SQLite and PostgreSQL): the side given wins over the patient's recorded one and reaches
the record, its PDF, its FHIR bundle, its saved files and their import; the patient page
shows both hips with their history and trend; two analyses are compared."""

from __future__ import annotations

import csv
import io
import json
import re
import secrets
import subprocess
import sys
from typing import Any

import httpx
import pytest
from pypdf import PdfReader

from app.services.fhir import SNOMED
from tests.conftest import (
    ADMIN_PASSWORD,
    HIP_A,
    PASSWORD,
    ROOT,
    LiveServer,
    csrf_from,
)

LEFT, RIGHT = "7771000", "24028007"  # SNOMED CT laterality qualifiers


def _patient(c: httpx.Client, **fields: Any) -> int:
    r = c.post("/api/v1/patients", json={"identifier": f"SIDE-{secrets.token_hex(4)}",
                                         **fields})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _analyse(c: httpx.Client, pid: int, body: dict[str, Any]) -> dict[str, Any]:
    r = c.post(f"/api/v1/patients/{pid}/analyses", json=body)
    assert r.status_code == 201, r.text
    return dict(r.json())


def _pdf_text(content: bytes) -> str:
    return " ".join(p.extract_text() for p in PdfReader(io.BytesIO(content)).pages)


def _laterality(bundle: dict[str, Any]) -> list[str]:
    obs = [e["resource"] for e in bundle["entry"]
           if e["resource"]["resourceType"] == "Observation"]
    assert len(obs) == 1
    site = obs[0]["bodySite"]
    return [c["code"] for ext in site.get("extension", [])
            for c in ext["valueCodeableConcept"]["coding"] if c["system"] == SNOMED]


def test_side_given_wins_over_the_patients(live_server: LiveServer) -> None:
    """The check of the issue: a left patient, an analysis of the right hip."""
    with live_server.api() as c:
        pid = _patient(c, side="left")
        a = _analyse(c, pid, {**HIP_A, "side": "right"})
        assert a["inputs"]["side"] == "right"
        got = c.get(f"/api/v1/analyses/{a['id']}").json()
        assert got["inputs"]["side"] == "right"
        assert c.get(f"/api/v1/patients/{pid}").json()["side"] == "left"  # unchanged
        text = _pdf_text(c.get(f"/api/v1/analyses/{a['id']}/report.pdf").content)
        assert "right hip" in text and "left hip" not in text
        bundle = c.get(f"/api/v1/analyses/{a['id']}/fhir").json()
        assert _laterality(bundle) == [RIGHT]
        assert "Right hip joint" in json.dumps(bundle)
        # without a side: the patient's one recorded hip
        b = _analyse(c, pid, HIP_A)
        assert b["inputs"]["side"] == "left"
        assert _laterality(c.get(f"/api/v1/analyses/{b['id']}/fhir").json()) == [LEFT]
        # a correction keeps its predecessor's side unless it names another
        fix = _analyse(c, pid, {**HIP_A, "ce_deg": 30.0, "previous_id": a["id"]})
        assert fix["inputs"]["side"] == "right"
    with live_server.browser_client() as web:
        page = web.get(f"/patients/{pid}").text
        right = page[page.index('id="hip-right"'):page.index('id="hip-left"')]
        left = page[page.index('id="hip-left"'):page.index('id="compare-button"')]
        assert f'href="/analyses/{fix["id"]}"' in right
        assert f'href="/analyses/{a["id"]}"' not in page  # superseded: current only
        assert f'href="/analyses/{b["id"]}"' in left
        assert f'href="/analyses/{fix["id"]}"' not in left
        assert 'class="trend-chart" data-side="right"' in right
        assert 'class="trend-chart" data-side="left"' in left
        result = web.get(f"/analyses/{a['id']}").text
        assert 'id="analysis-side">right hip<' in result
        report = web.get(f"/analyses/{a['id']}/report").text
        assert 'id="report-side">right hip<' in report


def test_side_defaults_and_refusals(live_server: LiveServer) -> None:
    with live_server.api() as c:
        both = _patient(c, side="both")
        r = c.post(f"/api/v1/patients/{both}/analyses", json=HIP_A)
        assert r.status_code == 422 and "side" in r.text and "both hips" in r.text
        assert c.get(f"/api/v1/patients/{both}/analyses").json()["total"] == 0
        assert _analyse(c, both, {**HIP_A, "side": "left"})["inputs"]["side"] == "left"
        r = c.post(f"/api/v1/patients/{both}/analyses", json={**HIP_A, "side": "up"})
        assert r.status_code == 422 and "side" in json.dumps(r.json()["detail"])
        unset = _patient(c)
        assert _analyse(c, unset, HIP_A)["inputs"]["side"] is None  # not recorded
        anonymous = c.post("/api/v1/analyses", json={**HIP_A, "side": "left"})
        assert anonymous.status_code == 201 and anonymous.json()["inputs"]["side"] == "left"
        plain = c.post("/api/v1/analyses", json=HIP_A).json()
        assert plain["inputs"]["side"] is None
        assert _laterality(c.get(f"/api/v1/analyses/{plain['id']}/fhir").json()) == []
        computed = c.post("/api/v1/compute", json={**HIP_A, "side": "left"})
        assert computed.status_code == 200 and computed.json()["inputs"]["side"] == "left"
        # the numbers do not depend on the side (right-hip convention, mirrored)
        assert computed.json()["results"]["stress"] == plain["results"]["stress"]


def test_saved_files_and_fhir_keep_the_side(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = _patient(c, side="right")
        a = _analyse(c, pid, {**HIP_A, "side": "left"})
    with live_server.browser_client() as web:
        saved = json.loads(web.get(f"/analyses/{a['id']}/export.json").text)
        rows = {r[0]: r[1] for r in csv.reader(io.StringIO(
            web.get(f"/analyses/{a['id']}/export.csv").text))}
    assert saved["inputs"]["side"] == "left" and rows["inputs.side"] == "left"
    with live_server.api() as c:
        # the JSON file with its patient block: back to that (right) patient, still left
        r = c.post("/api/v1/analyses/import", content=json.dumps(saved),
                   headers={"Content-Type": "application/json"})
        assert r.status_code == 201, r.text
        assert r.json()["patient_id"] == pid and r.json()["inputs"]["side"] == "left"
        # the CSV file without a patient: an analysis without a patient, still left
        r = c.post("/api/v1/analyses/import", content=_csv_without_patient(rows),
                   headers={"Content-Type": "text/csv"})
        assert r.status_code == 201, r.text
        assert r.json()["patient_id"] is None and r.json()["inputs"]["side"] == "left"
        # FHIR: an observation of the left hip of a patient recorded as right
        bundle = c.get(f"/api/v1/analyses/{a['id']}/fhir").json()
        assert _laterality(bundle) == [LEFT]
        r = c.post("/api/v1/fhir", json=_as_transaction(bundle),
                   headers={"Content-Type": "application/fhir+json"})
        assert r.status_code == 200, r.text
        new_ref = [e["response"]["location"] for e in r.json()["entry"]
                   if "Observation/" in e["response"]["location"]][0]
        new_id = int(new_ref.rsplit("-", 1)[-1])
        assert c.get(f"/api/v1/analyses/{new_id}").json()["inputs"]["side"] == "left"
        assert c.get(f"/api/v1/patients/{pid}").json()["side"] == "right"  # no conflict


def _csv_without_patient(rows: dict[str, str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["quantity", "value", "unit"])
    for k, v in rows.items():
        if k != "quantity" and not k.startswith("patient."):
            w.writerow([k, v, ""])
    return buf.getvalue()


def _as_transaction(bundle: dict[str, Any]) -> dict[str, Any]:
    """The exported document bundle as a transaction of its Patient and Observation."""
    entries = []
    for e in bundle["entry"]:
        res = e["resource"]
        if res["resourceType"] not in ("Patient", "Observation"):
            continue
        entries.append({"fullUrl": e.get("fullUrl"), "resource": res,
                        "request": {"method": "POST", "url": res["resourceType"]}})
    return {"resourceType": "Bundle", "type": "transaction", "entry": entries}


def test_form_side_and_mirrored_schematic(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = _patient(c, side="left")
    with live_server.browser_client() as web:
        form = web.get("/analyses/new", params={"patient_id": pid}).text
        assert 'id="schematic-box" data-side="left"' in form  # the one recorded hip
        assert 'value="left" checked' in form and "Analysing the LEFT hip" in form
        asked = web.get("/analyses/new", params={"patient_id": pid, "side": "right"}).text
        assert 'value="right" checked' in asked
        data = {"csrf_token": csrf_from(form), "patient_id": str(pid),
                "analysis_side": "right", **{k: str(v) for k, v in HIP_A.items()}}
        r = web.post("/analyses/new", data=data)
        assert r.status_code == 303, r.text[:500]
        aid = int(r.headers["location"].rsplit("/", 1)[-1])
        bad = web.post("/analyses/new", data={**data, "analysis_side": "middle"})
        assert bad.status_code == 422 and 'id="analysis_side-error"' in bad.text
    with live_server.api() as c:
        assert c.get(f"/api/v1/analyses/{aid}").json()["inputs"]["side"] == "right"


def test_cli_side() -> None:
    args = [f"--{k.replace('_', '-')}={v}" for k, v in HIP_A.items()]
    out = subprocess.run([sys.executable, "-m", "app.cli", "analyse", *args, "--side=left",
                          "--json"], capture_output=True, text=True, cwd=ROOT, check=False)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout)["inputs"]["side"] == "left"
    text = subprocess.run([sys.executable, "-m", "app.cli", "analyse", *args, "--side=right"],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    assert text.returncode == 0 and text.stdout.startswith("right hip")
    bad = subprocess.run([sys.executable, "-m", "app.cli", "analyse", *args, "--side=up"],
                         capture_output=True, text=True, cwd=ROOT, check=False)
    assert bad.returncode == 2 and "--side" in bad.stderr


def test_batch_side_column(live_server: LiveServer) -> None:
    mrn = f"BSIDE-{secrets.token_hex(3)}"
    cols = ["identifier", "side", *HIP_A]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    w.writerow([mrn, "Left", *HIP_A.values()])
    w.writerow([mrn, "right", *HIP_A.values()])
    w.writerow([mrn, "middle", *HIP_A.values()])
    with live_server.browser_client() as web:
        token = csrf_from(web.get("/batch").text)
        r = web.post("/batch", data={"csrf_token": token, "store": "on"},
                     files={"file": ("sides.csv", buf.getvalue().encode(), "text/csv")},
                     timeout=300)
        assert r.status_code == 200, r.text[:500]
        assert "side (analysed hip) must be left or right" in r.text
    with live_server.api() as c:
        found = c.get("/api/v1/patients", params={"query": mrn}).json()["items"]
        assert len(found) == 1
        items = c.get(f"/api/v1/patients/{found[0]['id']}/analyses").json()["items"]
        assert sorted(i["inputs"]["side"] for i in items) == ["left", "right"]


def test_compare_page(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = _patient(c, side="right")
        pre = _analyse(c, pid, {**HIP_A, "ce_deg": 12.0})
        post = _analyse(c, pid, {**HIP_A, "ce_deg": 32.0})
        other = _analyse(c, _patient(c), HIP_A)
    with live_server.browser_client() as web:
        page = web.get("/analyses/compare", params=[("id", post["id"]), ("id", pre["id"])])
        assert page.status_code == 200, page.text[:300]
        html = page.text
        assert f"Earlier (A): <a href=\"/analyses/{pre['id']}\">" in html  # older left
        row = re.search(r'<tr data-key="ce_deg" class="changed">(.*?)</tr>', html, re.S)
        assert row and "12.0" in row.group(1) and "32.0" in row.group(1)
        assert "+20.0" in row.group(1)
        pmax = re.search(r'<tr data-key="pmax_mpa"[^>]*>(.*?)</tr>', html, re.S)
        assert pmax and "−" in pmax.group(1)  # the stress falls with the larger ϑCE
        assert 'id="compare-other-patient"' not in html
        mixed = web.get("/analyses/compare", params={"a": pre["id"], "b": other["id"]})
        assert 'id="compare-other-patient"' in mixed.text
        assert web.get("/analyses/compare", params={"a": pre["id"]}).status_code == 422
        hidden = web.get("/analyses/compare", params={"a": pre["id"], "b": 2**31 - 1})
        assert hidden.status_code == 404
    with live_server.browser_client("res") as res:  # no access to patient records
        assert res.get("/analyses/compare",
                       params={"a": pre["id"], "b": post["id"]}).status_code == 404
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        events = list(csv.DictReader(io.StringIO(adm.get("/admin/audit.csv").text)))
    compared = {e["entity_id"] for e in events if e["action"] == "analysis.compare"
                and e["channel"] == "web" and e["actor"] == "clin"}
    assert {str(pre["id"]), str(post["id"])} <= compared


@pytest.mark.browser
def test_phone_patient_and_compare_pages(live_server: LiveServer,
                                         chromium_browser: Any) -> None:
    """At 390 px (and 768 px): both hips, their trend charts and the comparison fit the
    screen; the form mirrors the schematic when the left hip is chosen."""
    from playwright.sync_api import expect

    with live_server.api() as c:
        pid = _patient(c, side="left")
        first = _analyse(c, pid, {**HIP_A, "ce_deg": 14.0})
        second = _analyse(c, pid, HIP_A)
        _analyse(c, pid, {**HIP_A, "side": "right", "weight_kg": 80.0})
    context = chromium_browser.new_context(viewport={"width": 390, "height": 844},
                                           has_touch=True, is_mobile=True)
    page = context.new_page()
    page.set_default_timeout(20_000)

    def fits(where: str) -> None:
        width = page.evaluate("document.documentElement.scrollWidth")
        viewport = page.evaluate("window.innerWidth")
        assert width <= viewport, f"{where}: {width} px wide in a {viewport} px viewport"

    try:
        page.goto(live_server.url + "/login")
        page.fill("#username", "clin")
        page.fill("#password", PASSWORD)
        page.click("button[type=submit]")
        page.goto(f"{live_server.url}/patients/{pid}")
        expect(page.locator("#hip-right h3")).to_have_text("Right hip")
        expect(page.locator("#hip-left h3")).to_have_text("Left hip")
        chart = page.locator("#hip-left svg.trend-chart")
        expect(chart).to_be_visible()
        assert chart.locator("circle.pt-ce").count() == 2
        box = chart.bounding_box()
        assert box is not None and box["width"] <= 390
        fits("patient page")
        page.check(f"input[name=id][value='{first['id']}']")
        page.check(f"input[name=id][value='{second['id']}']")
        page.click("#compare-button")
        expect(page.locator("h1")).to_contain_text("Compare analyses")
        expect(page.locator("#compare-inputs tr[data-key=ce_deg] td.diff")).to_contain_text(
            "+18.0")
        fits("comparison page")
        page.goto(f"{live_server.url}/analyses/new?patient_id={pid}")
        box_el = page.locator("#schematic-box")
        expect(box_el).to_have_attribute("data-side", "left")
        page.check("input[name=analysis_side][value=right]")
        expect(box_el).to_have_attribute("data-side", "right")
        expect(page.locator("#side-caption")).to_contain_text("RIGHT hip")
        # mirrored: the analysed hip's ϑCE label sits on the left half for a left hip
        page.check("input[name=analysis_side][value=left]")
        svg = page.locator("#schematic").bounding_box()
        label = page.locator("#dim-ce_deg text").bounding_box()
        assert svg is not None and label is not None
        assert label["x"] + label["width"] / 2 < svg["x"] + svg["width"] / 2
        fits("form")
        page.set_viewport_size({"width": 768, "height": 1024})  # a tablet
        for url in (f"/patients/{pid}",
                    f"/analyses/compare?a={first['id']}&b={second['id']}"):
            page.goto(live_server.url + url)
            fits(url)
    finally:
        context.close()
