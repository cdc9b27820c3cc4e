"""The muscle-model research page over real HTTP: the published rows of Daniel 2004
Tab. 5.1, patient scaling, validation messages, access to analyses, file exports."""

from __future__ import annotations

import csv
import io
import json
import re

import httpx
import pytest

from hipmodel.optimisation import CRITERIA, PatientGeometry, optimise
from tests.conftest import ADMIN_PASSWORD, HIP_A, LiveServer

HIP_A_PELVIS = {k: HIP_A[k] for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")}


def _row(html: str, criterion: str) -> list[str]:
    """Cell texts of one criterion's row of the table."""
    m = re.search(rf'<tr data-criterion="{criterion}"[^>]*>(.*?)</tr>', html, re.S)
    assert m, f"no row for {criterion}"
    return [re.sub(r"<[^>]+>", "", c).strip()
            for c in re.findall(r"<td[^>]*>(.*?)</td>", m.group(1), re.S)]


@pytest.mark.parametrize(("model", "criterion", "published"), [
    ("9", "F1", (2.24, 0.12, -0.27, 2.26, 0.77)),
    ("9", "sigma2", (2.35, 0.09, -0.34, 2.38, 3.71)),
    ("27", "F1", (2.49, 0.24, -0.28, 2.51, 0.89)),
])
def test_reference_pelvis_reproduces_the_published_rows(
        live_server: LiveServer, model: str, criterion: str,
        published: tuple[float, ...]) -> None:
    with live_server.browser_client("res") as c:
        r = c.get("/research/muscles", params={"model": model, "criterion": criterion})
    assert r.status_code == 200
    html = r.text
    assert html.count("<tr data-criterion=") == len(CRITERIA)
    cells = _row(html, criterion)
    Rx, Ry, Rz, R, _theta, S = (float(v) for v in cells[2:8])
    for ours, pub in zip((Rx, Ry, Rz, R), published[:4], strict=True):
        assert abs(ours - pub) <= 0.02
    assert abs(S - published[4]) <= 0.1
    assert float(cells[8]) < 1e-6  # equilibrium residual [N·m]
    # the published values are shown beside ours, and the chart is inline SVG
    assert ", ".join(f"{v:g}" for v in published) in cells[-1]
    assert '<figure class="chart" id="muscle-chart"><svg' in html.replace("\n", "")
    assert 'id="muscle-forces"' in html and "gluteus medius" in html.lower()


def test_patient_pelvis_matches_the_library_and_has_no_published_column(
        live_server: LiveServer) -> None:
    with live_server.browser_client("res") as c:
        r = c.get("/research/muscles", params={"model": "9", **HIP_A_PELVIS})
    assert r.status_code == 200
    geometry = PatientGeometry(*(v * 1e-3 for v in HIP_A_PELVIS.values()))
    expected = optimise("9", "F1", geometry=geometry)
    cells = _row(r.text, "F1")
    assert float(cells[5]) == pytest.approx(expected.R_bw_magnitude, abs=0.006)
    assert cells[-1] == "–"
    assert "l 199.1 mm" in r.text


@pytest.mark.parametrize(("params", "field", "message"), [
    ({**HIP_A_PELVIS, "l_mm": "500"}, "l_mm",
     "l_mm (interhip distance l) must be between 100 and 300 mm; 500 mm was given"),
    ({**HIP_A_PELVIS, "x_mm": "abc"}, "x_mm", "must be a number in mm"),
    ({"l_mm": "199.1"}, "c_mm", "give all five radiograph parameters"),
    ({**HIP_A_PELVIS, "h_mm": "nan"}, "h_mm", "must be a finite number (80 to 220 mm)"),
    ({"model": "12"}, "model", "model must be one of 9, 27"),
])
def test_bad_parameters_are_named_with_unit_and_range(
        live_server: LiveServer, params: dict[str, str], field: str, message: str) -> None:
    with live_server.browser_client("res") as c:
        r = c.get("/research/muscles", params=params)
        assert r.status_code == 422
        assert message in r.text
        assert 'id="form-errors"' in r.text
        if field != "model":
            assert f'id="{field}-error" >' in r.text or f'id="{field}-error">' in r.text
        export = c.get("/research/muscles.csv", params=params)
        assert export.status_code == 422


def test_geometry_from_an_analysis_obeys_record_access(live_server: LiveServer) -> None:
    with live_server.api() as api:
        pid = api.post("/api/v1/patients", json={"identifier": "MUSC-1"}).json()["id"]
        aid = api.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
    with live_server.browser_client("admin", ADMIN_PASSWORD) as c:
        r = c.get("/research/muscles", params={"analysis": aid, "model": "9"})
        assert r.status_code == 200
        assert 'value="199.1"' in r.text and f"analysis #{aid}" in r.text
        assert f'/viewer/analyses/{aid}/muscles' in r.text
        page = c.get(f"/analyses/{aid}")
        assert f'href="/research/muscles?analysis={aid}"' in page.text
    # researchers may not read patient records, so not their pelvises either
    with live_server.browser_client("res") as c:
        r = c.get("/research/muscles", params={"analysis": aid})
        assert r.status_code == 404
        assert "199.1" not in r.text


def test_exports_hold_the_whole_table(live_server: LiveServer) -> None:
    with live_server.browser_client("res") as c:
        j = c.get("/research/muscles.json", params={"model": "27"})
        s = c.get("/research/muscles.csv", params={"model": "27"})
    assert j.status_code == 200 and "attachment" in j.headers["content-disposition"]
    data = json.loads(j.text)
    assert data["model"] == "27" and data["geometry_mm"] is None
    assert [d["criterion"] for d in data["results"]] == list(CRITERIA)
    f1 = next(d for d in data["results"] if d["criterion"] == "F1")
    assert f1["R_bw"] == pytest.approx(2.51, abs=0.02)
    assert len(f1["muscle_forces_N"]) == 27
    rows = list(csv.DictReader(io.StringIO(s.text)))
    assert len(rows) == len(CRITERIA)
    assert float(rows[0]["R_bw"]) == pytest.approx(f1["R_bw"], rel=1e-5)
    assert sum(1 for k in rows[0] if k.startswith("F_")) == 27


def test_research_page_needs_login(live_server: LiveServer) -> None:
    r = httpx.get(live_server.url + "/research/muscles")
    assert r.status_code == 303 and r.headers["location"].startswith("/login?next=")


@pytest.mark.parametrize("model", ["9", "27"])
def test_every_published_row_is_marked_with_its_reason(live_server: LiveServer,
                                                       model: str) -> None:
    from hipmodel.optimisation import PUBLISHED_TABLE_5_1, compare_published

    with live_server.browser_client("res") as c:
        html = c.get("/research/muscles", params={"model": model}).text
    assert 'id="reproduction-note"' in html
    for cid in CRITERIA:
        cmp = compare_published(optimise(model, cid))
        assert cmp is not None and cmp.published == PUBLISHED_TABLE_5_1[(model, cid)]
        m = re.search(rf'<tr data-criterion="{cid}"[^>]*>(.*?)</tr>', html, re.S)
        assert m, cid
        row = m.group(1)
        assert f'data-reproduced="{str(cmp.reproduced).lower()}"' in row, cid
        if cmp.reason:
            assert cmp.reason.split(":")[0].replace("&", "&amp;")[:40] in row.replace(
                "&#39;", "'"), cid
        else:
            assert 'class="reason"' not in row, cid
