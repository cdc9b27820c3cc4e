"""Archive import and export over real HTTP (SQLite and PostgreSQL): a saved analysis
(JSON, CSV) and a whole patient, exported from one live server and imported into a
second one on a fresh database; rejected files change nothing."""

from __future__ import annotations

import copy
import json
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from tests.conftest import (
    ADMIN_PASSWORD,
    HIP_A,
    HIP_A_NECROSIS,
    NO_FORCE,
    LiveServer,
    csrf_from,
    running_server,
)

PERSON = {"name": "Marija Horvat", "sex": "female", "birth_date": "1948-11-02",
          "side": "left", "notes": "left hip, 2nd visit"}


@pytest.fixture(scope="module")
def fresh_server(backend: str, tmp_path_factory: pytest.TempPathFactory
                 ) -> Iterator[LiveServer]:
    """A second live server on its own, fresh database (the "other installation")."""
    with running_server(backend, tmp_path_factory.mktemp(f"archive-{backend}")) as server:
        yield server


def _mrn() -> str:
    return f"ARC-{secrets.token_hex(4)}"


def _saved(server: LiveServer, fmt: str, inputs: dict[str, Any],
           **patient: str) -> tuple[int, str]:
    """Make an analysis through the form and download what "Save JSON/CSV" writes."""
    with server.browser_client() as c:
        token = csrf_from(c.get("/analyses/new").text)
        data = {k: str(v) for k, v in inputs.items() if k != "necrosis"}
        for k, v in (inputs.get("necrosis") or {}).items():
            data[f"necrosis_{k}"] = str(v)
        r = c.post("/analyses/new", data={**data, **patient, "csrf_token": token})
        assert r.status_code == 303, r.text
        aid = int(r.headers["location"].rsplit("/", 1)[1])
        saved = c.get(f"/analyses/{aid}/export.{fmt}")
        assert saved.status_code == 200
        return aid, saved.text


def _counts(server: LiveServer) -> tuple[int, int]:
    with server.api("admin") as c:
        return (c.get("/api/v1/patients").json()["total"],
                c.get("/api/v1/analyses").json()["total"])


def _stored(server: LiveServer, aid: int, fmt: str = "json") -> Any:
    """What "Save JSON" (or CSV) writes for analysis ``aid`` (the stored record; the API's
    response shape adds the null keys of its models)."""
    with server.browser_client("admin", ADMIN_PASSWORD) as c:
        r = c.get(f"/analyses/{aid}/export.{fmt}")
        assert r.status_code == 200
        return json.loads(r.text) if fmt == "json" else r.text


def _import(server: LiveServer, body: str | bytes, *, csv: bool = False,
            role: str = "clinician", path: str = "/api/v1/analyses/import") -> httpx.Response:
    ctype = "text/csv" if csv else "application/json"
    with server.api(role) as c:
        return c.post(path, content=body, headers={"Content-Type": ctype})


def test_json_round_trip_into_fresh_database(live_server: LiveServer,
                                             fresh_server: LiveServer) -> None:
    mrn = _mrn()
    aid, text = _saved(live_server, "json", HIP_A_NECROSIS, identifier=mrn, **PERSON)
    saved = json.loads(text)
    assert saved["format"] == "hipstress.analysis/1"
    assert saved["patient"] == {"identifier": mrn, **PERSON}
    before = _counts(fresh_server)

    r = _import(fresh_server, text)
    assert r.status_code == 201, r.text
    new = r.json()
    stored = _stored(fresh_server, new["id"])
    assert stored["inputs"] == new["inputs"] == saved["inputs"]
    assert stored["results"] == saved["results"]  # same model: the same numbers
    assert stored["summary"] == saved["summary"]
    assert stored["patient"] == saved["patient"]
    prov = new["provenance"]
    assert prov["format"] == "json" and prov["original_id"] == aid
    assert prov["original_created_at"] == saved["created_at"]
    assert prov["original_model_version"] == saved["model_version"]
    assert prov["original_created_by"] == "clin"
    assert prov["differences"] == [] and prov["n_differences"] == 0
    assert prov["tolerance"]["relative"] == 1e-9
    assert _counts(fresh_server) == (before[0] + 1, before[1] + 1)
    with fresh_server.api() as c:
        patient = c.get(f"/api/v1/patients/{new['patient_id']}").json()
        assert {k: patient[k] for k in ("identifier", *PERSON)} == {"identifier": mrn,
                                                                    **PERSON}
        # stored as read back
        assert c.get(f"/api/v1/analyses/{new['id']}").json()["provenance"] == prov
    assert new["superseded_in_source"] is False
    # the same file again: nothing new, 409 naming the analysis the first import made
    again = _import(fresh_server, text)
    assert again.status_code == 409, again.text
    assert f"#{new['id']}" in again.json()["detail"]
    assert _counts(fresh_server) == (before[0] + 1, before[1] + 1)


def test_csv_round_trip_into_fresh_database(live_server: LiveServer,
                                            fresh_server: LiveServer) -> None:
    mrn = _mrn()
    aid, text = _saved(live_server, "csv", HIP_A, identifier=mrn, name="Ivo Zupan")
    assert f"patient.identifier,{mrn}," in text
    with live_server.browser_client() as c:
        as_json = json.loads(c.get(f"/analyses/{aid}/export.json").text)

    r = _import(fresh_server, text, csv=True)
    assert r.status_code == 201, r.text
    new = r.json()
    stored = _stored(fresh_server, new["id"])
    assert stored["inputs"] == as_json["inputs"]
    assert stored["inputs"]["necrosis"] is None and stored["inputs"]["weight_kg"] == 70.0
    assert stored["results"] == as_json["results"]
    # and its CSV has the same rows, apart from the record's own id, dates and provenance
    keep = ("inputs.", "results.", "summary.", "patient.")
    rows = {ln for ln in text.splitlines() if ln.startswith(keep)}
    assert rows and rows == {ln for ln in _stored(fresh_server, new["id"], "csv").splitlines()
                             if ln.startswith(keep)}
    assert new["provenance"]["format"] == "csv"
    assert new["provenance"]["original_id"] == aid
    assert new["provenance"]["differences"] == []
    with fresh_server.api() as c:
        p = c.get(f"/api/v1/patients/{new['patient_id']}").json()
    assert p["identifier"] == mrn and p["name"] == "Ivo Zupan" and p["sex"] is None


def test_rejected_files_are_422_and_change_nothing(live_server: LiveServer,
                                                   fresh_server: LiveServer) -> None:
    _, text = _saved(live_server, "json", HIP_A, identifier=_mrn(), **PERSON)
    saved = json.loads(text)
    before = _counts(fresh_server)

    r = _import(fresh_server, text[: len(text) // 2])  # truncated
    assert r.status_code == 422
    assert "not valid JSON" in r.json()["detail"][0]["msg"]

    r = _import(fresh_server, json.dumps({"hello": "world"}))  # wrong schema
    assert r.status_code == 422
    missing = {tuple(e["loc"]) for e in r.json()["detail"]}
    assert {("body", "inputs"), ("body", "results"), ("body", "model_version")} <= missing

    r = _import(fresh_server, "name,age\nana,3\n", csv=True)  # a CSV of something else
    assert r.status_code == 422
    assert "quantity,value,unit" in r.json()["detail"][0]["msg"]

    bad = copy.deepcopy(saved)
    bad["inputs"]["c_mm"] = 6.09  # out of range: named with unit and range
    r = _import(fresh_server, json.dumps(bad))
    assert r.status_code == 422
    err = r.json()["detail"][0]
    assert err["loc"] == ["body", "inputs", "c_mm"]
    assert "c_mm" in err["msg"] and "mm" in err["msg"] and "20" in err["msg"] \
        and "120" in err["msg"]

    outside = copy.deepcopy(saved)  # valid inputs, no force: no patient either
    outside["inputs"].update({k: NO_FORCE[k] for k in ("l_mm", "c_mm", "h_mm", "z_mm",
                                                        "x_mm")})
    outside["patient"]["identifier"] = _mrn()
    r = _import(fresh_server, json.dumps(outside))
    assert r.status_code == 422
    assert r.json()["detail"]["reason"] == "negative_group_tension"

    r = _import(fresh_server, json.dumps({**saved, "format": "someone.else/3"}))
    assert r.status_code == 422 and "not a HIPSTRESS" in r.json()["detail"][0]["msg"]
    r = _import(fresh_server, b"\xff\xfe\x00garbage")
    assert r.status_code == 422

    r = _import(fresh_server, b"{" + b" " * (2 * 1024 * 1024) + b"}")  # above 2 MiB
    assert r.status_code == 413 and "2 MiB" in r.json()["detail"]

    assert _counts(fresh_server) == before
    with fresh_server.api() as c:
        found = c.get("/api/v1/patients", params={"query": outside["patient"]["identifier"]})
        assert found.json()["total"] == 0


def test_tampered_results_report_the_difference(live_server: LiveServer,
                                                fresh_server: LiveServer) -> None:
    _, text = _saved(live_server, "json", HIP_A)
    saved = json.loads(text)
    tampered = copy.deepcopy(saved)
    true_pmax = saved["results"]["stress"]["pmax_bw"]
    tampered["results"]["stress"]["pmax_bw"] = true_pmax * 1.01
    # within the tolerance (relative 1e-9): not reported
    tampered["results"]["force"]["R_bw"] = saved["results"]["force"]["R_bw"] * (1 + 1e-12)
    tampered["results"]["classification"]["overall"] = "normal-ish"

    r = _import(fresh_server, json.dumps(tampered))
    assert r.status_code == 201, r.text
    new = r.json()
    assert _stored(fresh_server, new["id"])["results"] == saved["results"]  # never the file's
    diff = new["provenance"]["differences"]
    assert diff == [
        {"quantity": "results.stress.pmax_bw", "old": true_pmax * 1.01, "new": true_pmax},
        {"quantity": "results.classification.overall", "old": "normal-ish",
         "new": saved["results"]["classification"]["overall"]},
    ]
    assert new["provenance"]["n_differences"] == 2
    # and on the new analysis's result page (its author sees it)
    with fresh_server.browser_client("admin", ADMIN_PASSWORD) as c:
        page = c.get(f"/analyses/{new['id']}").text
    assert 'id="import-differences"' in page and "results.stress.pmax_bw" in page
    assert "2 quantities differ" in page

    # the same in CSV: the tampered value as the CSV writes it
    _, csv_text = _saved(live_server, "csv", HIP_A)
    lines = [(f"results.stress.pmax_bw,{true_pmax * 2!r},m^-2"
              if ln.startswith("results.stress.pmax_bw,") else ln)
             for ln in csv_text.splitlines()]
    r = _import(fresh_server, "\n".join(lines) + "\n", csv=True)
    assert r.status_code == 201, r.text
    assert r.json()["provenance"]["differences"] == [
        {"quantity": "results.stress.pmax_bw", "old": true_pmax * 2, "new": true_pmax}]


def _chain(c: httpx.Client, pid: int) -> list[int]:
    ids = []
    prev = None
    for inputs in (HIP_A, {**HIP_A, "ce_deg": 28.0}, {**HIP_A, "ce_deg": 25.0}):
        r = c.post(f"/api/v1/patients/{pid}/analyses", json={**inputs, "previous_id": prev})
        assert r.status_code == 201, r.text
        prev = r.json()["id"]
        ids.append(prev)
    return ids


def test_patient_export_import_round_trip(live_server: LiveServer,
                                          fresh_server: LiveServer) -> None:
    mrn = _mrn()
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn, **PERSON}).json()["id"]
        chain = _chain(c, pid)  # A1 ← A2 ← A3 (each corrects the one before)
        lone = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A_NECROSIS).json()["id"]
        r = c.get(f"/api/v1/patients/{pid}/export")
        assert r.status_code == 200 and "attachment" in r.headers["content-disposition"]
        exported = r.json()
    assert exported["format"] == "hipstress.patient/1"
    assert exported["patient"] == {"identifier": mrn, **PERSON}
    assert [a["id"] for a in exported["analyses"]] == [*chain, lone]
    before = _counts(fresh_server)

    r = _import(fresh_server, json.dumps(exported), path="/api/v1/patients/import")
    assert r.status_code == 201, r.text
    body = r.json()
    new_pid = body["patient"]["id"]
    assert {k: body["patient"][k] for k in ("identifier", *PERSON)} == exported["patient"]
    new_of = {a["provenance"]["original_id"]: a for a in body["analyses"]}
    assert sorted(new_of) == sorted([*chain, lone])
    for old in exported["analyses"]:
        new = new_of[old["id"]]
        assert new["patient_id"] == new_pid
        assert new["inputs"] == old["inputs"]
        assert _stored(fresh_server, new["id"])["results"] == old["results"]
        assert new["provenance"]["format"] == "patient"
        assert new["provenance"]["differences"] == []
        want_prev = new_of[old["previous_id"]]["id"] if old["previous_id"] else None
        assert new["previous_id"] == want_prev
    assert _counts(fresh_server) == (before[0] + 1, before[1] + 4)
    with fresh_server.api() as c:
        listed = c.get(f"/api/v1/patients/{new_pid}/analyses").json()["items"]
        by_id = {a["id"]: a for a in listed}
        a1, a2, a3 = (new_of[i]["id"] for i in chain)
        assert by_id[a1]["superseded_by"] == a2 and by_id[a2]["superseded_by"] == a3
        assert by_id[a3]["superseded_by"] is None
        assert by_id[new_of[lone]["id"]]["superseded_by"] is None
        # the exported file of the imported patient is the original's again
        again = c.get(f"/api/v1/patients/{new_pid}/export").json()
    assert again["patient"] == exported["patient"]
    assert [a["inputs"] for a in again["analyses"]] == [a["inputs"]
                                                        for a in exported["analyses"]]

    # a second import of the same patient: 409, nothing changed
    after = _counts(fresh_server)
    r = _import(fresh_server, json.dumps(exported), path="/api/v1/patients/import")
    assert r.status_code == 409
    assert _counts(fresh_server) == after
    with fresh_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        trail = adm.get("/admin/audit").text
    assert "patient.import" in trail and "analysis.import" in trail


def test_patient_import_is_all_or_nothing(live_server: LiveServer,
                                          fresh_server: LiveServer) -> None:
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
        _chain(c, pid)
        exported = c.get(f"/api/v1/patients/{pid}/export").json()
    before = _counts(fresh_server)
    broken = copy.deepcopy(exported)
    broken["analyses"][2]["inputs"].update(  # the last one: outside the model, no force
        {k: NO_FORCE[k] for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")})
    r = _import(fresh_server, json.dumps(broken), path="/api/v1/patients/import")
    assert r.status_code == 422
    err = r.json()["detail"][0]
    assert err["loc"] == ["body", "analyses", 2, "inputs"]
    assert err["type"] == "model_domain.negative_group_tension"
    dangling = copy.deepcopy(exported)
    dangling["analyses"] = dangling["analyses"][1:]  # A2 corrects an A1 not in the file
    r = _import(fresh_server, json.dumps(dangling), path="/api/v1/patients/import")
    assert r.status_code == 422
    assert r.json()["detail"][0]["loc"] == ["body", "analyses", 0, "previous_id"]
    r = _import(fresh_server, json.dumps(exported)[:-10], path="/api/v1/patients/import")
    assert r.status_code == 422
    single = json.dumps(exported["analyses"][0])  # an analysis file at the patient route
    r = _import(fresh_server, single, path="/api/v1/patients/import")
    assert r.status_code == 422 and "analyses/import" in r.json()["detail"][0]["msg"]
    assert _counts(fresh_server) == before
    with fresh_server.api() as c:
        assert c.get("/api/v1/patients", params={
            "query": exported["patient"]["identifier"]}).json()["total"] == 0


def test_roles(live_server: LiveServer, fresh_server: LiveServer) -> None:
    _, text = _saved(live_server, "json", HIP_A, identifier=_mrn())
    saved = json.loads(text)
    before = _counts(fresh_server)
    # researchers: not with patient data ...
    assert _import(fresh_server, text, role="researcher").status_code == 403
    assert _counts(fresh_server) == before
    # ... but a file without it: stored without patient (a file saved before the format
    # key and the patient block existed reads the same)
    old_style = {k: v for k, v in saved.items() if k not in ("format", "patient")}
    r = _import(fresh_server, json.dumps(old_style), role="researcher")
    assert r.status_code == 201, r.text
    assert r.json()["patient_id"] is None
    assert _stored(fresh_server, r.json()["id"])["results"] == saved["results"]
    with fresh_server.api("clinician") as c:
        pid = c.post("/api/v1/patients", json={"identifier": _mrn()}).json()["id"]
    with fresh_server.api("researcher") as c:
        assert c.get(f"/api/v1/patients/{pid}/export").status_code == 403
        assert c.post("/api/v1/patients/import", json={}).status_code in (403, 422)
    # saved again, the analysis without patient has no patient block, but its provenance
    saved_res = _stored(fresh_server, r.json()["id"])
    assert "patient" not in saved_res and saved_res["provenance"]["original_id"] == saved["id"]


def test_web_upload_on_patient_page(live_server: LiveServer, fresh_server: LiveServer,
                                    tmp_path: Path) -> None:
    _, text = _saved(live_server, "json", HIP_A, identifier=_mrn())
    saved = json.loads(text)
    _, csv_text = _saved(live_server, "csv", HIP_A_NECROSIS)  # no patient
    mrn = _mrn()
    with fresh_server.browser_client() as c:
        token = csrf_from(c.get("/patients/new").text)
        r = c.post("/patients/new", data={"identifier": mrn, "csrf_token": token})
        assert r.status_code == 303
        url = r.headers["location"]
        page = c.get(url).text
        assert 'id="import-form"' in page and 'enctype="multipart/form-data"' in page
        assert f'href="{url}/export"' in page
        token = csrf_from(page)
        before = _counts(fresh_server)

        def upload(name: str, body: str, tok: str = token) -> httpx.Response:
            return c.post(f"{url}/import", data={"csrf_token": tok},
                          files={"file": (name, body.encode(), "application/octet-stream")})

        # without the CSRF token: refused
        assert upload("a.json", text, "wrong").status_code == 403
        # the file of another patient: refused on the page, with the reason
        r = upload("a.json", text)
        assert r.status_code == 422 and 'id="import-error"' in r.text
        assert "another patient" in r.text
        r = upload("a.json", text[:100])  # truncated
        assert r.status_code == 422 and "not valid JSON" in r.text
        r = upload("big.json", "{" + " " * (2 * 1024 * 1024 + 70 * 1024) + "}")
        assert r.status_code == 413 and "2 MiB" in r.text
        r = upload("big.json", "{" + " " * (2 * 1024 * 1024) + "}")  # inside the form limit
        assert r.status_code == 413 and "2 MiB" in r.text
        assert _counts(fresh_server) == before

        # a file without patient block goes to this patient
        no_block = json.dumps({k: v for k, v in saved.items() if k != "patient"})
        r = upload("hip.json", no_block)
        assert r.status_code == 303, r.text
        result = c.get(r.headers["location"])
        assert 'id="import-note"' in result.text and "Every result agrees" in result.text
        assert f'href="{url}"' in result.text  # linked to the patient
        r = upload("hip.csv", csv_text)
        assert r.status_code == 303, r.text
        assert "CSV file" in c.get(r.headers["location"]).text
        assert _counts(fresh_server) == (before[0], before[1] + 2)

        exported = c.get(f"{url}/export")
        assert exported.status_code == 200
        assert "attachment" in exported.headers["content-disposition"]
        data = json.loads(exported.text)
    assert data["patient"]["identifier"] == mrn and len(data["analyses"]) == 2
    assert data["analyses"][1]["inputs"]["necrosis"] == HIP_A_NECROSIS["necrosis"]
