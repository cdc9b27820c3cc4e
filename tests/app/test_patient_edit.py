"""Editable patients (issue 19 part 6) over real HTTP: PATCH with ETag / If-Match (a
stale version → 412, nothing changed), identifier changes for administrators only, the
rules of patient creation, an audit row per changed field (never its value), and the
Edit page, which keeps what was typed and shows what changed meanwhile."""

from __future__ import annotations

import csv
import io
import re
import secrets
from typing import Any

from tests.conftest import ADMIN_PASSWORD, LiveServer


def _mrn() -> str:
    return f"EDT-{secrets.token_hex(4)}"


def _patient(server: LiveServer, **fields: Any) -> int:
    with server.api() as c:
        r = c.post("/api/v1/patients", json={"identifier": _mrn(), **fields})
        assert r.status_code == 201, r.text
        return int(r.json()["id"])


def _audit(server: LiveServer, pid: int) -> list[dict[str, str]]:
    with server.browser_client("admin", ADMIN_PASSWORD) as adm:
        body = adm.get("/admin/audit.csv").text
    events = [e for e in csv.DictReader(io.StringIO(body))
              if e["entity"] == "patient" and e["entity_id"] == str(pid)]
    return sorted(events, key=lambda e: int(e["id"]))  # oldest first


def test_patch_name_with_etag(live_server: LiveServer) -> None:
    pid = _patient(live_server, name="Ana Novak", sex="female", birth_date="1951-03-14")
    with live_server.api() as c:
        r = c.get(f"/api/v1/patients/{pid}")
        tag = r.headers["etag"]
        assert tag.startswith('"') and tag.endswith('"')
        r = c.patch(f"/api/v1/patients/{pid}", json={"name": "Ana Kovač", "notes": "x"},
                    headers={"If-Match": tag})
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["name"] == "Ana Kovač" and body["notes"] == "x"
        assert body["sex"] == "female" and body["birth_date"] == "1951-03-14"  # unchanged
        new_tag = r.headers["etag"]
        assert new_tag != tag
        assert c.get(f"/api/v1/patients/{pid}").headers["etag"] == new_tag

        # the old version is stale now: 412, nothing changed
        r = c.patch(f"/api/v1/patients/{pid}", json={"name": "Someone"},
                    headers={"If-Match": tag})
        assert r.status_code == 412, r.text
        assert "changed since you read it" in r.json()["detail"]
        assert c.get(f"/api/v1/patients/{pid}").json()["name"] == "Ana Kovač"

        # null clears a field; "*" matches any version
        r = c.patch(f"/api/v1/patients/{pid}", json={"notes": None},
                    headers={"If-Match": "*"})
        assert r.status_code == 200 and r.json()["notes"] is None
    events = _audit(live_server, pid)
    updates = [e["action"] for e in events if e["action"].startswith("patient.update")]
    assert updates == ["patient.update.name", "patient.update.notes",
                       "patient.update.notes"]
    assert all(e["channel"] == "api" and e["actor"] for e in events
               if e["action"].startswith("patient.update"))
    # which field, never its value
    assert not any("Kovač" in str(v) for e in events for v in e.values())


def test_patch_validation_and_roles(live_server: LiveServer) -> None:
    pid = _patient(live_server, name="Ivo Zupan")
    other_mrn = _mrn()
    other = _patient(live_server)
    with live_server.api("admin") as adm:
        assert adm.patch(f"/api/v1/patients/{other}",
                         json={"identifier": other_mrn}).status_code == 200
    with live_server.api() as c:
        for body, field in (({"birth_date": "2999-01-01"}, "birth_date"),
                            ({"sex": "x"}, "sex"), ({"side": "middle"}, "side"),
                            ({"name": "a" * 201}, "name"), ({"height": 1}, "height"),
                            ({"identifier": None}, "identifier")):
            r = c.patch(f"/api/v1/patients/{pid}", json=body)
            assert r.status_code == 422, (body, r.text)
            assert field in r.text, (body, r.text)
        # clinicians do not change identifiers
        r = c.patch(f"/api/v1/patients/{pid}", json={"identifier": _mrn()})
        assert r.status_code == 403, r.text
        assert c.get(f"/api/v1/patients/{pid}").json()["name"] == "Ivo Zupan"
        assert c.patch("/api/v1/patients/999999", json={"name": "x"}).status_code == 404
    with live_server.api("researcher") as res:
        assert res.patch(f"/api/v1/patients/{pid}", json={"name": "x"}).status_code == 403
    with live_server.api("admin") as adm:
        # another patient's identifier, compared ignoring case and blanks
        r = adm.patch(f"/api/v1/patients/{pid}",
                      json={"identifier": f"  {other_mrn.lower()} "})
        assert r.status_code == 409, r.text
        new = _mrn()
        r = adm.patch(f"/api/v1/patients/{pid}", json={"identifier": new})
        assert r.status_code == 200 and r.json()["identifier"] == new
    actions = [e["action"] for e in _audit(live_server, pid)]
    assert "patient.update.identifier" in actions
    assert "patient.update.name" not in actions  # nothing else was changed


def _edit_form(page: str) -> dict[str, str]:
    """The hidden fields of the Edit page: CSRF token, version, the values it opened."""
    return dict(re.findall(r'<input type="hidden" name="([a-z_]+)" value="([^"]*)"', page))


def test_edit_page_and_stale_submit(live_server: LiveServer) -> None:
    pid = _patient(live_server, name="Marija Horvat", sex="female", side="left")
    with live_server.browser_client() as web:
        patient_page = web.get(f"/patients/{pid}").text
        assert f'href="/patients/{pid}/edit"' in patient_page
        page = web.get(f"/patients/{pid}/edit").text
        assert 'id="identifier-fixed"' in page  # a clinician sees it, cannot change it
        hidden = _edit_form(page)
        assert hidden["version"] and hidden["orig_name"] == "Marija Horvat"
        base = {**hidden, "name": "Marija Horvat", "sex": "female", "birth_date": "",
                "side": "left", "notes": ""}

        # invalid input: 422 beside the field, what was typed kept, nothing stored
        r = web.post(f"/patients/{pid}/edit", data={**base, "birth_date": "2999-01-01",
                                                     "notes": "typed"})
        assert r.status_code == 422
        assert "1890-01-01 and today" in r.text and ">typed</textarea>" in r.text

        # someone else changes the record meanwhile (over the API)
        with live_server.api() as c:
            assert c.patch(f"/api/v1/patients/{pid}",
                           json={"side": "right"}).status_code == 200
        r = web.post(f"/patients/{pid}/edit", data={**base, "name": "Marija Novak",
                                                     "notes": "typed note"})
        assert r.status_code == 412
        assert 'id="edit-stale"' in r.text and "Nothing was saved" in r.text
        assert '<tr data-field="side"><td>Hip examined</td><td>left</td><td>right</td>' \
            in r.text
        assert 'value="Marija Novak"' in r.text and ">typed note</textarea>" in r.text
        with live_server.api() as c:
            assert c.get(f"/api/v1/patients/{pid}").json()["name"] == "Marija Horvat"

        # saving again from the refreshed page applies what was typed
        again = _edit_form(r.text)
        assert again["version"] != hidden["version"] and again["orig_side"] == "right"
        r = web.post(f"/patients/{pid}/edit", data={**again, "name": "Marija Novak",
                                                     "sex": "female", "birth_date": "",
                                                     "side": "right", "notes": "typed note"})
        assert r.status_code == 303, r.text
        assert "Marija Novak" in web.get(f"/patients/{pid}").text
    actions = [e for e in _audit(live_server, pid) if e["action"].startswith("patient.upd")]
    assert [(e["action"], e["channel"]) for e in actions] == [
        ("patient.update.side", "api"), ("patient.update.name", "web"),
        ("patient.update.notes", "web")]


def test_edit_page_identifier_for_admins(live_server: LiveServer) -> None:
    pid = _patient(live_server)
    taken = _mrn()
    with live_server.api("admin") as adm:
        adm.post("/api/v1/patients", json={"identifier": taken}).raise_for_status()
    with live_server.browser_client("admin", ADMIN_PASSWORD) as web:
        page = web.get(f"/patients/{pid}/edit").text
        assert 'name="identifier"' in page
        hidden = _edit_form(page)
        data = {**hidden, "identifier": taken.lower(), "name": "", "sex": "",
                "birth_date": "", "side": "", "notes": ""}
        r = web.post(f"/patients/{pid}/edit", data=data)
        assert r.status_code == 409 and "already exists" in r.text
        new = _mrn()
        r = web.post(f"/patients/{pid}/edit", data={**data, "identifier": new})
        assert r.status_code == 303, r.text
    with live_server.api() as c:
        assert c.get(f"/api/v1/patients/{pid}").json()["identifier"] == new
