"""Physiognomic cup (hip-models.md §8): the API over real HTTP, the page, the CLI and the
figures; numbers checked against hipmodel.cup, refusals against its reasons."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from app.figures.cup import cycle_svg, maps_svg
from hipmodel.activity import synthetic_walking
from hipmodel.cup import DEFAULT_HOLE, CupHole, cup_stress, cup_stress_single
from tests.conftest import LiveServer, csrf_from

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "docs" / "data" / "synthetic_walking.csv"
WALK = [-49.9, 0.0, -234.8]  # % BW: 240 % BW, down and 12° lateral
DEG = math.pi / 180


def _ids(svg: str, prefix: str) -> list[str]:
    return [g.get("id") or "" for g in ET.fromstring(svg).iter()
            if (g.get("id") or "").startswith(prefix)]


def test_api_one_force_matches_the_model(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/cup", json={"force_pbw": WALK})
        assert r.status_code == 200, r.text
        d = r.json()
        ref = cup_stress_single(np.array(WALK) / 100, DEFAULT_HOLE)
        res = d["result"]
        assert d["kind"] == "force" and d["settings"]["hole"] == {
            "size_deg": 20.0, "theta_deg": 40.0, "phi_deg": 0.0}
        assert res["intact"]["pmax_bw"] == pytest.approx(float(ref.intact.p_max[0]), rel=1e-12)
        assert res["with_hole"]["pmax_bw"] == pytest.approx(float(ref.hole.p_max[0]), rel=1e-12)
        assert res["with_hole"]["pole_theta_a_deg"] == pytest.approx(
            math.degrees(ref.hole.theta_a[0]), rel=1e-12)
        assert res["pmax_change_pct"] == pytest.approx(
            100 * (res["with_hole"]["pmax_bw"] / res["intact"]["pmax_bw"] - 1), rel=1e-9)
        assert res["valid"] and res["pmax_change_pct"] > 0
        # another hole, orientation and radius are used as given
        r = c.post("/api/v1/cup", json={"force_pbw": WALK, "r_mm": 25, "beta_deg": 45,
                                        "hole": {"size_deg": 12, "theta_deg": 50,
                                                 "phi_deg": 95}})
        assert r.status_code == 200, r.text
        ref = cup_stress_single(np.array(WALK) / 100, CupHole(12 * DEG, 50 * DEG, 95 * DEG),
                                beta=45 * DEG, r=0.025)
        assert r.json()["result"]["with_hole"]["pmax_bw"] == pytest.approx(
            float(ref.hole.p_max[0]), rel=1e-12)


def test_api_activity_marks_invalid_samples(live_server: LiveServer) -> None:
    t, F = synthetic_walking(21)
    F[3] = [0.0, 0.0, 0.0]
    body = {"activity": {"t": t.tolist(), "force_pbw": F.tolist()},
            "hole": {"size_deg": 25, "theta_deg": 40, "phi_deg": 0}, "beta_deg": 10}
    with live_server.api() as c:
        r = c.post("/api/v1/cup", json=body)
        assert r.status_code == 200, r.text
        d = r.json()
    ref = cup_stress(F / 100, CupHole(25 * DEG, 40 * DEG, 0.0), beta=10 * DEG)
    assert d["kind"] == "activity" and len(d["samples"]) == 21
    s3 = d["samples"][3]
    assert not s3["valid"] and s3["intact"]["reason"] == "zero_force"
    assert s3["with_hole"]["pmax_bw"] is None and s3["with_hole"]["message"]
    reasons = [s["with_hole"].get("reason") for s in d["samples"]]
    assert reasons == [x or None for x in ref.hole.reason.tolist()]
    assert d["invalid_samples"] == int((~ref.hole.valid).sum())
    ok = [s["with_hole"]["pmax_bw"] for s in d["samples"] if s["with_hole"]["valid"]]
    assert d["maxima"]["with_hole_pmax_bw"]["value"] == max(ok)


@pytest.mark.parametrize(("body", "field"), [
    ({"force_pbw": WALK, "hole": {"size_deg": 70}}, ["body", "hole", "size_deg"]),
    ({"force_pbw": WALK, "hole": {"theta_deg": "40"}}, ["body", "hole", "theta_deg"]),
    ({"force_pbw": WALK, "r_mm": 5}, ["body", "r_mm"]),
    ({"force_pbw": WALK, "gamma_deg": 500}, ["body", "gamma_deg"]),
    ({"force_pbw": [1.0, 2.0]}, ["body", "force_pbw"]),
    ({"force_pbw": [1.0, 2.0, 1e6]}, ["body", "force_pbw", 2]),
    ({"force_pbw": WALK, "colour": "red"}, ["body", "colour"]),
    ({"activity": {"t": [0, 1], "force_pbw": [WALK]}}, ["body", "activity"]),
    ({}, ["body"]),
])
def test_api_invalid_input_is_422_naming_the_field(live_server: LiveServer, body: dict,
                                                   field: list) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/cup", json=body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert isinstance(detail, list)
    assert detail[0]["loc"] == field
    if field[-1] == "size_deg":
        assert "between 1 and 45 deg" in detail[0]["msg"]
    if field == ["body", "force_pbw", 2]:
        assert "% BW" in detail[0]["msg"]


@pytest.mark.parametrize(("body", "reason"), [
    ({"force_pbw": WALK, "hole": {"size_deg": 30, "theta_deg": 70}}, "hole_beyond_rim"),
    ({"force_pbw": WALK, "hole": {"size_deg": 30, "theta_deg": 55, "phi_deg": 270}},
     "hole_crosses_loaded_border"),
    ({"force_pbw": [0, 0, 0]}, "zero_force"),
    ({"force_pbw": [0, 0, 100]}, "force_outside_acetabulum"),
    ({"activity": {"t": [0], "force_pbw": [WALK]},
      "hole": {"size_deg": 45, "theta_deg": 50}}, "hole_beyond_rim"),
])
def test_api_outside_validity_is_reported_not_computed(live_server: LiveServer, body: dict,
                                                       reason: str) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/cup", json=body)
    assert r.status_code == 422, r.text
    d = r.json()["detail"]
    assert d["reason"] == reason
    assert ("validity" in d["message"]) == (reason != "zero_force")  # zero: nothing to say


def test_api_needs_a_key_and_is_documented(live_server: LiveServer) -> None:
    import httpx

    assert httpx.post(live_server.url + "/api/v1/cup", json={"force_pbw": WALK}).status_code \
        == 401
    with live_server.api() as c:
        doc = c.get("/openapi.json").json()
    op = doc["paths"]["/api/v1/cup"]["post"]
    assert set(op["responses"]) >= {"200", "401", "422"}
    refs = json.dumps(op["responses"]["422"])
    assert "ModelDomainErrorResponse" in refs and "ValidationErrorResponse" in refs
    schemas = doc["components"]["schemas"]
    assert schemas["HoleInput"]["properties"]["size_deg"]["maximum"] == 45.0
    assert "CupResponse" in schemas


def test_api_idempotency_key_replays(live_server: LiveServer) -> None:
    with live_server.api() as c:
        h = {"Idempotency-Key": "cup-test-1"}
        a = c.post("/api/v1/cup", json={"force_pbw": WALK}, headers=h)
        b = c.post("/api/v1/cup", json={"force_pbw": WALK}, headers=h)
        other = c.post("/api/v1/cup", json={"force_pbw": [-40, 0, -230]}, headers=h)
    assert a.status_code == b.status_code == 200
    assert b.headers.get("Idempotent-Replayed") == "true" and b.json() == a.json()
    assert other.status_code == 422


def test_page_one_force_activity_and_refusal(live_server: LiveServer) -> None:
    with live_server.browser_client("clin") as c:
        assert 'href="/research/cup"' in c.get("/research").text
        form = c.get("/research/cup")
        assert form.status_code == 200 and 'id="cup-form"' in form.text
        token = csrf_from(form.text)
        r = c.post("/research/cup", data={"csrf_token": token, "mode": "force",
                                          "fx": "-49.9", "fy": "0", "fz": "-234.8"})
        assert r.status_code == 200, r.text
        ref = cup_stress_single(np.array(WALK) / 100, DEFAULT_HOLE)
        assert f"{ref.hole.p_max[0]:.0f}" in r.text and f"{ref.intact.p_max[0]:.0f}" in r.text
        maps = r.text[r.text.index('id="cup-maps"'):]
        svg = maps[maps.index("<svg"):maps.index("</svg>") + 6]
        assert svg.count("<image") == 4  # two stress meshes (rasterised), two colour bars
        assert _ids(svg, "intact-hole") and _ids(svg, "hole-hole")
        # an activity upload (the activity CSV format)
        r = c.post("/research/cup", data={"csrf_token": token, "mode": "activity"},
                   files={"file": ("walk.csv", EXAMPLE.read_bytes(), "text/csv")})
        assert r.status_code == 200, r.text
        assert r.text.count("<tr data-index=") == 101
        assert 'id="cup-chart"' in r.text and 'id="cup-maps"' in r.text
        # the example in the dysplastic orientation: the medial hole is unloaded
        r = c.post("/research/cup", data={"csrf_token": token, "example": "1", "beta": "10"})
        assert r.status_code == 200 and "+0.00" in r.text
        # refused: a hole across the loaded border, with the reason
        r = c.post("/research/cup", data={"csrf_token": token, "mode": "force",
                                          "fx": "-49.9", "fy": "0", "fz": "-234.8",
                                          "hole_size": "30", "hole_theta": "55",
                                          "hole_phi": "270"})
        assert r.status_code == 422
        assert 'data-reason="hole_crosses_loaded_border"' in r.text
        # bad input: the field, unit and range
        r = c.post("/research/cup", data={"csrf_token": token, "mode": "force",
                                          "fx": "1", "fy": "0", "fz": "-200",
                                          "hole_size": "abc"})
        assert r.status_code == 422 and "hole_size_deg" in r.text and "1 and 45 deg" in r.text
        r = c.post("/research/cup", data={"csrf_token": token, "mode": "activity"},
                   files={"file": ("x.csv", b"a,b\n1,2\n", "text/csv")})
        assert r.status_code == 422 and "Fx, Fy and Fz" in r.text


def _cup(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", "cup", *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)


def test_cli_json_contract(tmp_path: Path) -> None:
    out = _cup("--force", *map(str, WALK), "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    ref = cup_stress_single(np.array(WALK) / 100, DEFAULT_HOLE)
    assert d["result"]["with_hole"]["pmax_bw"] == pytest.approx(float(ref.hole.p_max[0]))
    out = _cup(str(EXAMPLE), "--json", "--hole-size", "25")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    assert len(d["samples"]) == 101 and d["settings"]["hole"]["size_deg"] == 25
    assert d["maxima"]["pmax_ratio"]["value"] > 1
    text = _cup(str(EXAMPLE))
    assert text.returncode == 0 and "max with_hole_pmax_bw" in text.stdout
    bad = _cup("--force", *map(str, WALK), "--hole-size", "30", "--hole-theta", "70",
               "--json")
    assert bad.returncode == 2
    err = json.loads(bad.stdout)["error"]
    assert err["kind"] == "outside_model_validity" and err["field"] == "hole_beyond_rim"
    bad = _cup("--force", *map(str, WALK), "--r-mm", "5", "--json")
    assert bad.returncode == 2 and json.loads(bad.stdout)["error"]["field"] == "r_mm"
    both = _cup(str(EXAMPLE), "--force", "1", "2", "3")
    assert both.returncode == 2 and "either" in both.stderr


def test_figures_show_both_cups_and_refusals() -> None:
    t, F = synthetic_walking(11)
    F[2] = 0.0
    res = cup_stress(F / 100, DEFAULT_HOLE)
    svg = maps_svg(res, 0, DEFAULT_HOLE.size)
    assert svg.count("<image") == 4 and _ids(svg, "hole-pole") and _ids(svg, "intact-pole")
    bad = maps_svg(res, 2, DEFAULT_HOLE.size)
    assert _ids(bad, "intact-invalid") and _ids(bad, "hole-invalid")
    chart = cycle_svg(res, t, "cycle")
    assert _ids(chart, "curve-intact") and _ids(chart, "curve-hole")
    assert _ids(chart, "invalid-hole")
