"""Imports keep a record's history (issue 19 part 5), over real HTTP: the saved file of
a superseded analysis imports as superseded (never current), the same file twice makes
nothing new (409 naming the analysis), a patient block with a stored MRN but another
name/sex/birth date is refused (409, nothing stored), and identifiers are compared
ignoring case and surrounding blanks on the patient page too."""

from __future__ import annotations

import json
import secrets
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from tests.conftest import HIP_A, LiveServer, csrf_from, running_server

PERSON = {"name": "Ana Novak", "sex": "female", "birth_date": "1951-03-14"}


@pytest.fixture(scope="module")
def fresh_server(backend: str, tmp_path_factory: pytest.TempPathFactory
                 ) -> Iterator[LiveServer]:
    """A second installation on its own, fresh database."""
    with running_server(backend, tmp_path_factory.mktemp(f"history-{backend}")) as server:
        yield server


def _mrn() -> str:
    return f"HIS-{secrets.token_hex(4)}"


def _saved(server: LiveServer, aid: int, fmt: str = "json") -> str:
    with server.browser_client() as c:
        r = c.get(f"/analyses/{aid}/export.{fmt}")
        assert r.status_code == 200
        return r.text


def _corrected_pair(server: LiveServer, mrn: str) -> tuple[int, int]:
    """A patient with analysis ``old`` corrected by ``new`` (weight 70 → 72 kg)."""
    with server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn, **PERSON}).json()["id"]
        old = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
        r = c.post(f"/api/v1/patients/{pid}/analyses",
                   json={**HIP_A, "weight_kg": 72.0, "previous_id": old})
        assert r.status_code == 201, r.text
        return old, r.json()["id"]


def _import(server: LiveServer, body: str, *, csv: bool = False) -> httpx.Response:
    with server.api() as c:
        return c.post("/api/v1/analyses/import", content=body.encode(),
                      headers={"Content-Type": "text/csv" if csv else "application/json"})


def _counts(server: LiveServer) -> tuple[int, int]:
    with server.api("admin") as c:
        return (c.get("/api/v1/patients").json()["total"],
                c.get("/api/v1/analyses").json()["total"])


def _ids(c: httpx.Client, path: str, **params: Any) -> set[int]:
    r = c.get(path, params={"limit": 100, **params})
    assert r.status_code == 200, r.text
    return {a["id"] for a in r.json()["items"]}


def test_superseded_file_imports_as_superseded(live_server: LiveServer,
                                               fresh_server: LiveServer) -> None:
    mrn = _mrn()
    old, new = _corrected_pair(live_server, mrn)
    text = _saved(live_server, old)
    assert json.loads(text)["superseded_by"] == new

    r = _import(fresh_server, text)
    assert r.status_code == 201, r.text
    imported = r.json()
    assert imported["superseded_in_source"] is True and imported["superseded_by"] is None
    assert imported["provenance"]["original_superseded_by"] == new
    pid = imported["patient_id"]
    with fresh_server.api() as c:
        assert c.get(f"/api/v1/analyses/{imported['id']}").json()["superseded_in_source"]
        assert imported["id"] not in _ids(c, f"/api/v1/patients/{pid}/analyses",
                                          current_only="true")
        assert imported["id"] not in _ids(c, "/api/v1/analyses", current_only="true")
        assert imported["id"] in _ids(c, f"/api/v1/patients/{pid}/analyses")

    # the current analysis's file imports as current, and is listed before the other
    current = _import(fresh_server, _saved(live_server, new)).json()
    assert current["superseded_in_source"] is False
    with fresh_server.api() as c:
        listed = c.get(f"/api/v1/patients/{pid}/analyses").json()["items"]
        assert [a["id"] for a in listed] == [current["id"], imported["id"]]
        assert _ids(c, f"/api/v1/patients/{pid}/analyses", current_only="true") \
            == {current["id"]}

    with fresh_server.browser_client() as web:
        page = web.get(f"/patients/{pid}").text  # current only by default
        assert f'href="/analyses/{imported["id"]}"' not in page
        page = web.get(f"/patients/{pid}?all=true").text
        assert "superseded in the source archive" in page
        result = web.get(f"/analyses/{imported['id']}").text
        assert 'id="source-superseded-banner"' in result
        assert "Superseded in the source archive" in result
        change = web.get(f"/analyses/new?previous_id={imported['id']}").text
        assert 'id="source-superseded-previous"' in change
        report = web.get(f"/analyses/{imported['id']}/report").text
        assert 'id="report-source-superseded"' in report
        listing = web.get("/analyses?all=true").text
        assert "superseded in the source archive" in listing
        assert f'data-id="{imported["id"]}"' not in web.get("/analyses").text

    # exported from here and imported again elsewhere, it stays superseded
    again = json.loads(_saved(fresh_server, imported["id"]))
    assert again["superseded_in_source"] is True
    with live_server.api() as c:
        pid_src = c.get(f"/api/v1/analyses/{old}").json()["patient_id"]
    r = _import(live_server, json.dumps(again))
    assert r.status_code == 201, r.text
    assert r.json()["superseded_in_source"] is True and r.json()["patient_id"] == pid_src


def test_same_file_twice_is_409_and_stores_nothing(live_server: LiveServer,
                                                   fresh_server: LiveServer) -> None:
    mrn = _mrn()
    old, _new = _corrected_pair(live_server, mrn)
    text = _saved(live_server, old)
    first = _import(fresh_server, text)
    assert first.status_code == 201, first.text
    first_id = first.json()["id"]
    before = _counts(fresh_server)

    again = _import(fresh_server, text)
    assert again.status_code == 409, again.text
    assert f"analysis #{first_id}" in again.json()["detail"]
    # the CSV of the same analysis is the same file
    csv_again = _import(fresh_server, _saved(live_server, old, "csv"), csv=True)
    assert csv_again.status_code == 409, csv_again.text
    assert f"#{first_id}" in csv_again.json()["detail"]
    assert _counts(fresh_server) == before

    # a changed input makes another file (a new analysis)
    edited = json.loads(text)
    edited["inputs"]["weight_kg"] = 71.0
    r = _import(fresh_server, json.dumps(edited))
    assert r.status_code == 201, r.text
    assert _counts(fresh_server) == (before[0], before[1] + 1)

    # on the patient page: a clear message with a link to the analysis
    pid = first.json()["patient_id"]
    with fresh_server.browser_client() as web:
        token = csrf_from(web.get(f"/patients/{pid}").text)
        r = web.post(f"/patients/{pid}/import", data={"csrf_token": token},
                     files={"file": ("a.json", text.encode(), "application/json")})
        assert r.status_code == 409
        assert 'id="import-error"' in r.text and "already imported" in r.text
        assert f'<a href="/analyses/{first_id}" id="import-existing">' in r.text
    assert _counts(fresh_server) == (before[0], before[1] + 1)


@pytest.mark.parametrize("change", [{"name": "Someone Else"}, {"sex": "male"},
                                    {"birth_date": "1960-01-01"}])
def test_patient_block_of_another_person_is_409(live_server: LiveServer,
                                                fresh_server: LiveServer,
                                                change: dict[str, str]) -> None:
    mrn = _mrn()
    with fresh_server.api() as c:
        r = c.post("/api/v1/patients", json={"identifier": mrn, **PERSON})
        assert r.status_code == 201
        pid = r.json()["id"]
    old, _ = _corrected_pair(live_server, f"SRC-{mrn}")
    saved = json.loads(_saved(live_server, old))
    # the file names the same MRN (other case, blanks around) but another person
    saved["patient"] = {**saved["patient"], "identifier": f"  {mrn.lower()} ", **change}
    before = _counts(fresh_server)
    r = _import(fresh_server, json.dumps(saved))
    assert r.status_code == 409, r.text
    field = next(iter(change)).replace("_", " ")
    assert f"another {field}" in r.json()["detail"]
    assert _counts(fresh_server) == before
    with fresh_server.api() as c:
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == 0

    # the same on the patient page: refused, nothing stored
    with fresh_server.browser_client() as web:
        token = csrf_from(web.get(f"/patients/{pid}").text)
        r = web.post(f"/patients/{pid}/import", data={"csrf_token": token},
                     files={"file": ("a.json", json.dumps(saved).encode(),
                                     "application/json")})
        assert r.status_code == 409 and 'id="import-error"' in r.text
    assert _counts(fresh_server) == before


def test_identifiers_compared_ignoring_case_and_blanks(live_server: LiveServer,
                                                       fresh_server: LiveServer) -> None:
    mrn = _mrn()
    with fresh_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": mrn, **PERSON}).json()["id"]
    old, _ = _corrected_pair(live_server, f"SRC-{mrn}")
    saved = json.loads(_saved(live_server, old))
    saved["patient"] = {**saved["patient"], "identifier": f" {mrn.lower()}  ",
                        "name": "ANA  NOVAK"}  # the same name, other case and spacing
    body = json.dumps(saved)
    with fresh_server.browser_client() as web:
        token = csrf_from(web.get(f"/patients/{pid}").text)
        r = web.post(f"/patients/{pid}/import", data={"csrf_token": token},
                     files={"file": ("a.json", body.encode(), "application/json")})
        assert r.status_code == 303, r.text
    # and over the API, the file finds the same patient
    saved["id"] = None  # another source analysis (no id), so not the same file
    r = _import(fresh_server, json.dumps(saved))
    assert r.status_code == 201, r.text
    assert r.json()["patient_id"] == pid
    with fresh_server.api() as c:
        assert c.get(f"/api/v1/patients/{pid}/analyses").json()["total"] == 2


def test_patient_file_keeps_links_and_marks_missing_successors(
        live_server: LiveServer, fresh_server: LiveServer) -> None:
    mrn = _mrn()
    old, new = _corrected_pair(live_server, mrn)
    with live_server.browser_client() as web:
        data = json.loads(web.get(f"/patients/{_patient_of(live_server, old)}/export").text)
    assert [a["id"] for a in data["analyses"]] == [old, new]
    # a file holding only the superseded analysis: superseded in the source archive
    partial = {**data, "patient": {**data["patient"], "identifier": f"{mrn}-P"},
               "analyses": data["analyses"][:1]}
    with fresh_server.api() as c:
        r = c.post("/api/v1/patients/import", json=partial)
        assert r.status_code == 201, r.text
        (only,) = r.json()["analyses"]
        assert only["superseded_in_source"] is True
        pid = r.json()["patient"]["id"]
        assert _ids(c, f"/api/v1/patients/{pid}/analyses", current_only="true") == set()
        # the whole file: the correction linked here, nothing superseded in the source
        r = c.post("/api/v1/patients/import", json=data)
        assert r.status_code == 201, r.text
        a, b = r.json()["analyses"]
        assert a["superseded_by"] == b["id"] and b["previous_id"] == a["id"]
        assert not a["superseded_in_source"] and not b["superseded_in_source"]
        # the single file of the first analysis is now "already imported" there
        dup = c.post("/api/v1/analyses/import", content=_saved(live_server, old).encode(),
                     headers={"Content-Type": "application/json"})
        assert dup.status_code == 409, dup.text
        assert f"#{a['id']}" in dup.json()["detail"]


def _patient_of(server: LiveServer, aid: int) -> int:
    with server.api() as c:
        return int(c.get(f"/api/v1/analyses/{aid}").json()["patient_id"])
