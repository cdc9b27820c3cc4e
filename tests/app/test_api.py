"""REST API /api/v1 over real HTTP against ``hipstress serve`` (SQLite and PostgreSQL)."""

from __future__ import annotations

import io
import secrets
import time

import pytest
from pypdf import PdfReader

from tests.conftest import HIP_A, HIP_A_NECROSIS, NO_FORCE, LiveServer


def _mrn() -> str:
    return f"MRN-{secrets.token_hex(4)}"


def test_compute_hip_a(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=HIP_A_NECROSIS)
    assert r.status_code == 200, r.text
    body = r.json()
    res = body["results"]
    # Spec section 9 (Daniel 2004, Tab. 5.5): R/W_B 2.78, p_max/W_B 3595 m^-2 published;
    # the reduction model of the core gives 2.772 and 3582 (within 0.4 %).
    assert res["force"]["R_bw"] == pytest.approx(2.772, abs=0.01)
    assert res["stress"]["pmax_bw"] == pytest.approx(3582, rel=0.005)
    assert res["stress"]["pmax_mpa"] == pytest.approx(3582 * 686.7 / 1e6, rel=0.005)
    assert res["necrosis_stress"]["valid"] is True
    assert res["necrosis_stress"]["pmax_bw"] > res["stress"]["pmax_bw"]
    assert body["inputs"]["l_mm"] == 199.1
    assert {c["name"] for c in res["classification"]["criteria"]} >= {"centre_edge_angle"}
    # nothing stored
    with live_server.api() as c:
        before = c.get("/api/v1/analyses").json()["total"]
        c.post("/api/v1/compute", json=HIP_A)
        assert c.get("/api/v1/analyses").json()["total"] == before


def test_compute_validation_names_field_unit_range(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json={**HIP_A, "c_mm": 6.09})
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert detail[0]["loc"][-1] == "c_mm"
        assert "c_mm" in detail[0]["msg"] and "mm" in detail[0]["msg"]
        assert "20" in detail[0]["msg"] and "120" in detail[0]["msg"]
        r = c.post("/api/v1/compute", json={k: v for k, v in HIP_A.items() if k != "r_mm"})
        assert r.status_code == 422
        assert any(e["loc"][-1] == "r_mm" for e in r.json()["detail"])
        for bad in ({**HIP_A, "l_mm": "abc"}, {**HIP_A, "extra": 1}, [1, 2], "null",
                    {**HIP_A, "necrosis": {"theta_deg": 4}}):
            r = c.post("/api/v1/compute", json=bad)
            assert r.status_code == 422, bad
        r = c.post("/api/v1/compute", content=b"{not json", headers={
            "Content-Type": "application/json"})
        assert r.status_code == 422


def test_model_domain_error_is_422_with_reason(live_server: LiveServer) -> None:
    with live_server.api() as c:
        r = c.post("/api/v1/compute", json=NO_FORCE)
        assert r.status_code == 422
        detail = r.json()["detail"]
        assert detail["reason"] == "negative_group_tension"
        assert "validity" in detail["message"]
        # Beyond the stress model only (issue 19): computed, the reading incomplete.
        r = c.post("/api/v1/compute", json={**HIP_A, "ce_deg": -30})
    assert r.status_code == 200
    assert r.json()["results"]["classification"]["complete"] is False


@pytest.mark.parametrize("headers", [
    {}, {"X-API-Key": "hsk_wrong"}, {"Authorization": "Bearer hsk_wrong"},
    {"Authorization": "Basic Zm9vOmJhcg=="},
])
def test_unauthenticated_is_401(live_server: LiveServer, headers: dict[str, str]) -> None:
    import httpx

    r = httpx.post(live_server.url + "/api/v1/compute", json=HIP_A, headers=headers)
    assert r.status_code == 401
    assert "WWW-Authenticate" in r.headers
    r = httpx.get(live_server.url + "/api/v1/patients", headers=headers)
    assert r.status_code == 401


def test_bearer_key_works(live_server: LiveServer) -> None:
    import httpx

    r = httpx.post(live_server.url + "/api/v1/compute", json=HIP_A,
                   headers={"Authorization": f"Bearer {live_server.keys['clinician']}"})
    assert r.status_code == 200


def test_patients_create_search_read(live_server: LiveServer) -> None:
    mrn = _mrn()
    with live_server.api() as c:
        r = c.post("/api/v1/patients", json={"identifier": mrn, "name": "Ana Novak",
                                             "sex": "female", "birth_date": "1961-03-04",
                                             "side": "right"})
        assert r.status_code == 201, r.text
        p = r.json()
        assert p["identifier"] == mrn and p["birth_date"] == "1961-03-04"
        assert c.post("/api/v1/patients", json={"identifier": mrn}).status_code == 409
        found = c.get("/api/v1/patients", params={"query": mrn}).json()
        assert [x["id"] for x in found["items"]] == [p["id"]] and found["total"] == 1
        by_name = c.get("/api/v1/patients", params={"query": "ana nov"}).json()
        assert p["id"] in [x["id"] for x in by_name["items"]]
        assert c.get("/api/v1/patients", params={"query": "%"}).json()["total"] == 0
        assert c.get(f"/api/v1/patients/{p['id']}").json()["name"] == "Ana Novak"
        assert c.get("/api/v1/patients/999999").status_code == 404
        assert c.post("/api/v1/patients", json={"identifier": ""}).status_code == 422
        assert c.post("/api/v1/patients", json={"identifier": "x",
                                                "birth_date": "2999-01-01"}).status_code == 422
        assert c.post("/api/v1/patients", json={"identifier": "y",
                                                "sex": "robot"}).status_code == 422


def test_pagination(live_server: LiveServer) -> None:
    tag = secrets.token_hex(3)
    with live_server.api() as c:
        for i in range(5):
            c.post("/api/v1/patients", json={"identifier": f"PG{tag}-{i}"}).raise_for_status()
        first = c.get("/api/v1/patients", params={"query": f"PG{tag}", "limit": 2}).json()
        second = c.get("/api/v1/patients", params={"query": f"PG{tag}", "limit": 2,
                                                   "offset": 2}).json()
        assert first["total"] == 5 and len(first["items"]) == 2
        assert not {x["id"] for x in first["items"]} & {x["id"] for x in second["items"]}
        assert c.get("/api/v1/patients", params={"limit": 0}).status_code == 422
        assert c.get("/api/v1/patients", params={"limit": 101}).status_code == 422
        assert c.get("/api/v1/patients", params={"offset": -1}).status_code == 422


def test_store_read_list_analysis_and_pdf(live_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
        r = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A_NECROSIS)
        assert r.status_code == 201, r.text
        a = r.json()
        assert set(a) >= {"id", "patient_id", "created_at", "created_by", "inputs",
                          "results", "model_version"}
        assert a["patient_id"] == pid and a["created_by"] == "api:test-clinician"
        assert a["results"]["force"]["R_bw"] == pytest.approx(2.772, abs=0.01)
        assert a["inputs"]["necrosis"]["size_deg"] == 28.0
        got = c.get(f"/api/v1/analyses/{a['id']}").json()
        assert got["results"] == a["results"] and got["inputs"] == a["inputs"]
        listed = c.get(f"/api/v1/patients/{pid}/analyses").json()
        assert [x["id"] for x in listed["items"]] == [a["id"]]
        # a change is a new analysis linked to the previous one; the old one is unchanged
        r2 = c.post(f"/api/v1/patients/{pid}/analyses",
                    json={**HIP_A, "ce_deg": 20.0, "previous_id": a["id"]})
        assert r2.status_code == 201
        b = r2.json()
        assert b["previous_id"] == a["id"] and b["id"] != a["id"]
        assert c.get(f"/api/v1/analyses/{a['id']}").json()["inputs"]["ce_deg"] == 32.0
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == 2
        pdf = c.get(f"/api/v1/analyses/{a['id']}/report.pdf")
        assert pdf.status_code == 200
        assert pdf.headers["content-type"] == "application/pdf"
        text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(pdf.content)).pages)
        assert "2.77" in text and "3582" in text
        assert len(PdfReader(io.BytesIO(pdf.content)).pages) == 2  # numbers, pictures
        assert c.get("/api/v1/analyses/999999").status_code == 404
        assert c.get("/api/v1/analyses/999999/report.pdf").status_code == 404
        assert c.post("/api/v1/patients/999999/analyses", json=HIP_A).status_code == 404
        bad = c.post(f"/api/v1/patients/{pid}/analyses", json=NO_FORCE)
        assert bad.status_code == 422 and bad.json()["detail"]["reason"]
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == 2


def test_previous_of_other_patient_refused(live_server: LiveServer) -> None:
    with live_server.api() as c:
        p1 = c.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
        p2 = c.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
        a = c.post(f"/api/v1/patients/{p1}/analyses", json=HIP_A).json()
        r = c.post(f"/api/v1/patients/{p2}/analyses", json={**HIP_A, "previous_id": a["id"]})
        assert r.status_code == 422


def test_researcher_computes_but_sees_no_patients(live_server: LiveServer) -> None:
    with live_server.api("clinician") as clin:
        pid = clin.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
        aid = clin.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
    with live_server.api("researcher") as res:
        assert res.post("/api/v1/compute", json=HIP_A).status_code == 200
        assert res.get("/api/v1/patients").status_code == 403
        assert res.get(f"/api/v1/patients/{pid}").status_code == 403
        assert res.post("/api/v1/patients", json={"identifier": _mrn()}).status_code == 403
        assert res.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).status_code == 403
        assert res.get(f"/api/v1/analyses/{aid}").status_code == 404
        assert res.get(f"/api/v1/analyses/{aid}/report.pdf").status_code == 404
        own = res.post("/api/v1/analyses", json=HIP_A)
        assert own.status_code == 201 and own.json()["patient_id"] is None
        assert res.get(f"/api/v1/analyses/{own.json()['id']}").status_code == 200
        ids = [x["id"] for x in res.get("/api/v1/analyses").json()["items"]]
        assert own.json()["id"] in ids and aid not in ids
    with live_server.api("clinician") as clin:
        # another user's anonymous analysis is private to its author (and admins)
        assert clin.get(f"/api/v1/analyses/{own.json()['id']}").status_code == 404
    with live_server.api("admin") as adm:
        assert adm.get(f"/api/v1/analyses/{own.json()['id']}").status_code == 200


def test_health_probes(live_server: LiveServer) -> None:
    import httpx

    assert httpx.get(live_server.url + "/healthz").json() == {"status": "ok"}
    r = httpx.get(live_server.url + "/readyz")
    assert r.status_code == 200 and r.json()["database"] is True
    for _ in range(600):  # the start-up warm-up ends within seconds and says so
        if httpx.get(live_server.url + "/readyz").json()["warmed_up"] is True:
            break
        time.sleep(0.1)
    else:
        raise AssertionError("the report warm-up did not finish in 60 s")


def test_openapi_documents_paths(live_server: LiveServer) -> None:
    import httpx

    spec = httpx.get(live_server.url + "/openapi.json").json()
    paths = spec["paths"]
    for p in ("/api/v1/compute", "/api/v1/patients", "/api/v1/patients/{patient_id}/analyses",
              "/api/v1/analyses/{analysis_id}", "/api/v1/analyses/{analysis_id}/report.pdf"):
        assert p in paths, p
    assert {"401", "422"} <= set(paths["/api/v1/compute"]["post"]["responses"])
    created = paths["/api/v1/patients"]["post"]["responses"]
    assert {"401", "403", "409", "422", "201"} <= set(created)
    assert "R_bw" in spec["components"]["schemas"]["ForceResult"]["properties"]


def test_security_headers(live_server: LiveServer) -> None:
    import httpx

    with live_server.api() as c:
        r = c.get("/api/v1/patients")
    assert r.headers["cache-control"] == "no-store"
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["x-frame-options"] == "SAMEORIGIN"
    page = httpx.get(live_server.url + "/login")
    assert page.headers["cache-control"] == "no-store"
    css = httpx.get(live_server.url + "/static/css/app.css")
    assert css.status_code == 200 and css.headers.get("cache-control") != "no-store"
