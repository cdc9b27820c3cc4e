"""Nomogram charts, pages and JSON; activity CLI contract and page over a live server."""

from __future__ import annotations

import json
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import httpx
import numpy as np
import pytest

from app.figures.nomograms import chart_svg
from app.services.nomograms import reading_from_values, reading_json
from hipmodel.nomograms import J1_Z, J2_H, J2_Z, J7_R_BW
from tests.conftest import HIP_A, LiveServer, csrf_from

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "data" / "synthetic_walking.csv"
NS = {"s": "http://www.w3.org/2000/svg"}


def _ids(svg: str, prefix: str) -> list[str]:
    root = ET.fromstring(svg)
    return [g.get("id") or "" for g in root.iter() if (g.get("id") or "").startswith(prefix)]


def _texts(svg: str) -> str:
    """All text of the SVG without blanks (mathtext splits labels into tspans)."""
    return "".join("".join("".join(t.itertext()).split()) for t in ET.fromstring(svg).iter(
        "{http://www.w3.org/2000/svg}text"))


def test_svgs_are_real_charts() -> None:
    rd = reading_from_values({})
    j1 = chart_svg("J1", rd)
    assert len(_ids(j1, "curve-")) == len(J1_Z)
    assert "l/2[cm]" in _texts(j1) and "R/W" in _texts(j1)
    assert _ids(j1, "reading-path") and _ids(j1, "reading-point")
    j3 = chart_svg("J3", rd)  # C = 4 cm, nearest to the example's 4.5 cm
    assert len(_ids(j3, "curve-")) == len(J2_H) * len(J2_Z)
    assert "ϑ" in _texts(j3) and "[°]" in _texts(j3) and "C=4cm" in _texts(j3)
    assert _ids(j3, "reading-path")
    assert not _ids(chart_svg("J2", rd), "reading-path")
    j8 = chart_svg("J8", rd)  # ϑR + ϑCE ≈ 31° → J.9, so J.8 has no path
    j9 = chart_svg("J9", rd)
    assert len(_ids(j8, "curve-")) == len(J7_R_BW)
    assert "p" in _texts(j9) and "[°]" in _texts(j9) and _ids(j9, "reading-path")


def test_reading_json_of_the_worked_example() -> None:
    d = reading_json(reading_from_values({}))
    assert [s["chart"] for s in d["steps"]] == ["J1", "J3", "J9"]
    assert d["nomogram"]["pmax_mpa"] == pytest.approx(3.10, abs=0.01)
    assert d["direct"]["pmax_mpa"] == pytest.approx(3.22, abs=0.01)
    assert d["relative_difference"] == pytest.approx(
        d["nomogram"]["pmax_mpa"] / d["direct"]["pmax_mpa"] - 1, rel=1e-9)


def test_nomograms_cli(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "app.cli", "nomograms", "-o", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [f"J{i}.svg" for i in range(1, 10)] + ["nomograms.pdf"])
    assert (tmp_path / "nomograms.pdf").read_bytes().startswith(b"%PDF")
    assert b"R/W" in (tmp_path / "J1.svg").read_bytes()


def test_nomograms_cli_rules_and_errors(tmp_path: Path) -> None:
    hip = ["--l-mm", "170", "--c-mm", "45", "--h-mm", "130", "--z-mm", "40", "--ce-deg",
           "25", "--r-mm", "25", "--weight-n", "750"]
    readings = {}
    for rule in ("nearest", "interpolated"):
        out = subprocess.run([sys.executable, "-m", "app.cli", "nomograms", "-o",
                              str(tmp_path / rule), "--rule", rule, *hip],
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr
        readings[rule] = json.loads(out.stdout)
        assert readings[rule]["rule"] == rule
    direct = readings["nearest"]["direct"]
    assert direct == readings["interpolated"]["direct"]  # the rule changes only the reading
    assert readings["nearest"]["nomogram"]["theta_R_deg"] == pytest.approx(6.21, abs=0.01)
    assert readings["interpolated"]["nomogram"]["theta_R_deg"] == pytest.approx(5.92, abs=0.01)
    out = subprocess.run([sys.executable, "-m", "app.cli", "nomograms", "-o",
                          str(tmp_path / "e"), "--errors"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)["reading_errors"]
    assert {(r["rule"], r["direct_x"]) for r in rows} == {
        ("nearest", "own"), ("nearest", "chart"), ("interpolated", "own"),
        ("interpolated", "chart")}
    by = {(r["rule"], r["direct_x"]): r for r in rows}
    assert by["nearest", "own"]["mean_pct"] > by["interpolated", "own"]["mean_pct"]


def _activity(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", "activity", *args],
                          capture_output=True, text=True, timeout=120)


def test_activity_cli_json_contract(tmp_path: Path) -> None:
    out = _activity(str(EXAMPLE), "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert len(d["samples"]) == 101 and d["invalid_samples"] == 0
    s = d["samples"][16]
    assert set(s) >= {"t", "R_bw", "theta_Ra_deg", "normal", "dysplastic"}
    assert set(s["normal"]) >= {"pole_theta_deg", "pmax_bw", "theta_Ra_deg"}
    pm = [x["normal"]["pmax_bw"] for x in d["samples"]]
    assert d["maxima"]["normal_pmax_bw"]["value"] == max(pm)
    assert d["maxima"]["normal_pmax_bw"]["t"] == d["samples"][int(np.argmax(pm))]["t"]
    # OrthoLoad-like layout: blanks, units after the names, extra columns, one bad row
    f = tmp_path / "ol.txt"
    f.write_text("Time_s Fx_pBW Fy_pBW Fz_pBW F_pBW\n0.00 -30 10 -230 232\n"
                 "0.01 x 10 -230 232\n0.02 250 0 60 257\n", encoding="utf-8")
    d = json.loads(_activity(str(f), "--json", "--r-mm", "25").stdout)
    assert [x["valid"] for x in d["samples"]] == [True, False, False]
    assert d["samples"][1]["normal"]["reason"] == "not_a_number"
    assert d["samples"][2]["normal"]["reason"] == "force_outside_acetabulum"
    assert d["samples"][0]["normal"]["pmax_bw"] > 0 and d["settings"]["r_mm"] == 25
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n", encoding="utf-8")
    r = _activity(str(bad), "--json")
    assert r.returncode == 2 and json.loads(r.stdout)["error"]["kind"] == "invalid_input"


def test_pages_over_a_live_server(live_server: LiveServer) -> None:
    from sqlalchemy import select

    from app.core.db import Database
    from app.models import User
    from app.schemas.inputs import HipInputs
    from app.services.analyses import create_analysis

    db = Database(live_server.database_url)
    with db.session() as s:  # an analysis of the user "clin" (API keys are their own users)
        clin = s.scalars(select(User).where(User.username == "clin")).one()
        aid = create_analysis(s, HipInputs(**HIP_A), user=clin).id
    db.dispose()
    with live_server.browser_client("clin") as c:
        assert 'href="/research"' in c.get("/research").text
        page = c.get("/research/nomograms", params={"analysis": aid})
        assert page.status_code == 200, page.text
        assert 'id="nomogram-reading"' in page.text and "/static/js/nomograms.js" in page.text
        assert "<script>" not in page.text
        j = c.get("/research/nomograms/reading.json", params={"analysis": aid}).json()
        assert j["inputs"]["x_mm"] == pytest.approx(HIP_A["x_mm"])
        assert j["direct"]["R_bw"] == pytest.approx(2.78, rel=0.01)  # hip A, spec §9
        assert j["rule"] == "interpolated" and set(j["nearest"]) == {
            "R_bw", "theta_R_deg", "pmax_mpa", "relative_difference"}
        assert 'data-row="nearest"' in page.text
        for _ in range(600):  # the error table is computed once, in a worker
            if 'id="nomogram-errors-pending"' not in page.text:
                break
            time.sleep(1)
            page = c.get("/research/nomograms", params={"analysis": aid})
        assert page.text.count('<tr data-rule="') == 4  # both rules, own and chart x
        svg = c.get("/research/nomograms/J1.svg", params={"analysis": aid})
        assert svg.headers["content-type"].startswith("image/svg+xml")
        assert _ids(svg.text, "reading-path")
        assert c.get("/research/nomograms", params={"analysis": 2**31 - 1}).status_code == 404
        sl = c.get("/research/nomograms/reading.json", params={"l_mm": 999}).status_code
        assert sl == 422
        form = c.get("/research/activity")
        token = form.text.split('name="csrf_token" value="')[1].split('"')[0]
        r = c.post("/research/activity", data={"csrf_token": token, "r_mm": "27"},
                   files={"file": ("walk.csv", EXAMPLE.read_bytes(), "text/csv")})
        assert r.status_code == 200, r.text
        assert 'id="activity-chart"' in r.text and 'id="activity-map"' in r.text
        assert r.text.count('<tr data-index=') == 101
        bad = c.post("/research/activity", data={"csrf_token": token},
                     files={"file": ("x.csv", b"a,b\n1,2\n", "text/csv")})
        assert bad.status_code == 422 and "Fx, Fy and Fz" in bad.text


@pytest.mark.parametrize("page", ["/research/activity", "/research/cup"])
def test_upload_limit_is_the_one_the_page_states(live_server: LiveServer, page: str) -> None:
    """The pages accept CSV files up to 2 MiB (the body limit lets them through), answer
    a larger one with their own message, and only a far larger body gets the 413."""
    from app.services.activity import MAX_UPLOAD_BYTES

    rows = EXAMPLE.read_text().splitlines()
    body = "\n".join(rows[:1] + rows[1:] * 5)  # ~500 valid samples
    with live_server.browser_client("clin") as c:
        token = csrf_from(c.get(page).text)

        def post(data: bytes) -> httpx.Response:
            return c.post(page, data={"csrf_token": token, "r_mm": "27"},
                          files={"file": ("walk.csv", data, "text/csv")})

        # 1.5 MiB: padded with blank lines, which the parser skips
        ok = body.encode() + b"\n" * (3 * MAX_UPLOAD_BYTES // 4 - len(body))
        assert 1024 * 1024 < len(ok) <= MAX_UPLOAD_BYTES
        r = post(ok)
        assert r.status_code == 200, r.text[:400]
        big = post(b"t,Fx,Fy,Fz\n" + b"0,1,2,3\n" * (MAX_UPLOAD_BYTES // 8 + 1))
        assert big.status_code == 422 and "larger than 2 MiB" in big.text
        assert post(b"0" * (4 * MAX_UPLOAD_BYTES)).status_code == 413
