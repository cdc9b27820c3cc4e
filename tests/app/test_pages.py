"""HTML pages over real HTTP: login, CSRF, the form with inline messages, result page,
report, exports, roles and soft delete (SQLite and PostgreSQL)."""

from __future__ import annotations

import csv
import io
import json
import re
import secrets
import time

import httpx
import pytest

from tests.conftest import ADMIN_PASSWORD, HIP_A, NO_FORCE, LiveServer, csrf_from


def _form(values: dict[str, object], token: str, **extra: str) -> dict[str, str]:
    data = {k: str(v) for k, v in values.items() if k != "necrosis"}
    n = values.get("necrosis")
    if isinstance(n, dict):
        data.update({f"necrosis_{k}": str(v) for k, v in n.items()})
    return {**data, "csrf_token": token, **extra}


def _new_analysis(c: httpx.Client, values: dict[str, object], **extra: str) -> httpx.Response:
    token = csrf_from(c.get("/analyses/new").text)
    return c.post("/analyses/new", data=_form(values, token, **extra))


def test_pages_require_login(live_server: LiveServer) -> None:
    for path in ("/", "/patients", "/analyses/new", "/analyses/1", "/admin/audit"):
        r = httpx.get(live_server.url + path)
        assert r.status_code == 303 and r.headers["location"].startswith("/login?next=")
    r = httpx.get(live_server.url + "/login")
    assert r.status_code == 200 and 'name="password"' in r.text


def test_login_wrong_password_and_csrf(live_server: LiveServer) -> None:
    with httpx.Client(base_url=live_server.url) as c:
        token = csrf_from(c.get("/login").text)
        r = c.post("/login", data={"username": "clin", "password": "nope", "csrf_token": token})
        assert r.status_code == 401 and "wrong password" in r.text
        r = c.post("/login", data={"username": "clin", "password": "test-password-1"})
        assert r.status_code == 403  # no CSRF token
        r = c.post("/login", data={"username": "clin", "password": "test-password-1",
                                   "csrf_token": token, "next": "//evil.example/"})
        assert r.status_code == 303 and r.headers["location"] == "/"
        # the session is renewed at login: the old token no longer works
        assert c.post("/logout", data={"csrf_token": token}).status_code == 403
        r = c.post("/logout", data={"csrf_token": csrf_from(c.get("/patients").text)})
        assert r.status_code == 303
        assert c.get("/patients").status_code == 303


def test_logout_ends_the_session_on_the_server(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        assert c.get("/patients").status_code == 200
        stolen = dict(c.cookies)
        r = c.post("/logout", data={"csrf_token": csrf_from(c.get("/patients").text)})
        assert r.status_code == 303
    # A copy of the cookie taken before the logout no longer opens anything.
    with httpx.Client(base_url=live_server.url, cookies=stolen, follow_redirects=False) as c:
        r = c.get("/patients")
        assert r.status_code == 303 and r.headers["location"].startswith("/login")
        assert c.get("/api/v1/patients").status_code == 401
    # Logging in again works, with a new session.
    with live_server.browser_client() as c:
        assert c.get("/patients").status_code == 200


def test_form_shows_three_parts_and_schematic(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        html = c.get("/analyses/new").text
    assert "1 · Patient" in html and "2 · Hip parameters" in html and "3 · Optional" in html
    for field in ("c_mm", "h_mm", "z_mm", "x_mm", "l_mm", "r_mm", "ce_deg", "weight_kg",
                  "necrosis_theta_deg", "identifier"):
        assert f'name="{field}"' in html
        if field.endswith(("_mm", "_deg")) and not field.startswith("necrosis"):
            assert f'id="dim-{field}"' in html  # a dimension on the schematic radiograph
    assert 'id="schematic"' in html and "js/form.js" in html


def test_invalid_form_rerenders_with_messages(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        r = _new_analysis(c, {**HIP_A, "c_mm": "609", "r_mm": "", "l_mm": "abc",
                              "necrosis_theta_deg": "4"})
        assert r.status_code == 422
        html = r.text
        assert "c_mm (pelvic width C) must be between 20 and 120 mm; 609 mm was given" in html
        assert "Femoral head radius is required (15 to 40 mm)" in html
        assert "Interhip distance must be a number in mm" in html
        assert "give all three necrosis values, or none" in html
        assert 'value="609"' in html  # the typed values are kept
        # decimal comma accepted
        r = _new_analysis(c, {**HIP_A, "c_mm": "60,9"})
        assert r.status_code == 303


def test_model_domain_error_explained(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        # A pelvis without a force (beyond the stress model alone is an incomplete
        # reading, tests/app/test_incomplete_reading.py).
        r = _new_analysis(c, {**NO_FORCE, "identifier": f"NEW-{secrets.token_hex(3)}"})
        assert r.status_code == 422
        assert "No result for this hip" in r.text and "muscle groups cannot balance" in r.text
        assert "validity. outside" not in r.text.lower()
        ident = re.search(r'name="identifier" type="text" value="([^"]+)"', r.text)
        assert ident is not None
        # no patient was stored for a failed analysis
    with live_server.api() as api:
        assert api.get("/api/v1/patients", params={"query": ident.group(1)}).json()["total"] == 0


def test_full_flow_result_report_exports(live_server: LiveServer) -> None:
    mrn = f"WEB-{secrets.token_hex(4)}"
    with live_server.browser_client() as c:
        r = _new_analysis(c, {**HIP_A, "necrosis": {"theta_deg": 4, "phi_deg": 180,
                                                    "size_deg": 28}},
                          identifier=mrn, name="Janez Kranjc", sex="male",
                          birth_date="1950-05-06", side="right")
        assert r.status_code == 303, r.text
        url = r.headers["location"]
        aid = int(url.rsplit("/", 1)[1])
        page = c.get(url).text
        assert mrn in page and "Janez Kranjc" in page
        for expected in ("2.77", "3582", "2.46", "MPa", "7781", "m⁻²", "m⁻³", "ϑ<sub>F</sub>",
                         "p<sub>max</sub>/W<sub>B</sub>", "Clinical reading", "at risk",
                         "p<sub>max</sub> &gt; 2 MPa"):
            assert expected in page, expected
        assert 'id="drawing-intact"' in page and 'id="drawing-necrosis"' in page
        report = c.get(f"/analyses/{aid}/report")
        assert report.status_code == 200
        assert "@page" in c.get("/static/css/report.css").text
        assert "Janez Kranjc" in report.text and "hipstress-models" in report.text
        pdf = c.get(f"/analyses/{aid}/report.pdf")
        assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
        saved = c.get(f"/analyses/{aid}/export.json")
        assert "attachment" in saved.headers["content-disposition"]
        data = json.loads(saved.text)
        assert data["id"] == aid and data["inputs"]["c_mm"] == 60.9
        assert data["results"]["force"]["R_bw"] == pytest.approx(2.772, abs=0.01)
        rows = list(csv.reader(io.StringIO(c.get(f"/analyses/{aid}/export.csv").text)))
        assert rows[0] == ["quantity", "value", "unit"]
        table = {r[0]: (r[1], r[2]) for r in rows[1:]}
        assert table["inputs.l_mm"] == ("199.1", "mm")
        assert float(table["results.stress.pmax_bw"][0]) == pytest.approx(3582, rel=0.005)
        assert table["results.stress.pmax_bw"][1] == "m^-2"
        assert table["results.stress.pmax_mpa"][1] == "MPa"
        # the patient page lists it
        pid = data["patient_id"]
        assert f'href="/analyses/{aid}"' in c.get(f"/patients/{pid}").text
        # "change": the form is prefilled; saving makes a new analysis linked to the old
        form = c.get(f"/analyses/new?previous_id={aid}").text
        assert 'value="199.1"' in form and f'name="previous_id" value="{aid}"' in form
        r = c.post("/analyses/new", data=_form({**HIP_A, "ce_deg": 25}, csrf_from(form),
                                               previous_id=str(aid)))
        assert r.status_code == 303
        new_page = c.get(r.headers["location"]).text
        assert f'corrects analysis <a href="/analyses/{aid}">#{aid}</a>' in new_page
        assert "Superseded by" in c.get(url).text
        old = json.loads(c.get(f"/analyses/{aid}/export.json").text)
        assert old["inputs"]["ce_deg"] == 32.0


def test_existing_identifier_adds_to_patient(live_server: LiveServer) -> None:
    mrn = f"EX-{secrets.token_hex(4)}"
    with live_server.browser_client() as c:
        r1 = _new_analysis(c, HIP_A, identifier=mrn)
        r2 = _new_analysis(c, HIP_A, identifier=mrn, name="ignored")
        assert r1.status_code == r2.status_code == 303
        a1 = json.loads(c.get(r1.headers["location"] + "/export.json").text)
        a2 = json.loads(c.get(r2.headers["location"] + "/export.json").text)
        assert a1["patient_id"] == a2["patient_id"] is not None


def test_patient_pages_search_and_soft_delete(live_server: LiveServer) -> None:
    mrn = f"DEL-{secrets.token_hex(4)}"
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/patients/new").text)
        bad = c.post("/patients/new", data={"identifier": "", "birth_date": "31.12.1960",
                                            "csrf_token": token})
        assert bad.status_code == 422 and "birth date must be a date" in bad.text
        r = c.post("/patients/new", data={"identifier": mrn, "name": "Marta Zupan",
                                          "csrf_token": token})
        assert r.status_code == 303
        pid = int(r.headers["location"].rsplit("/", 1)[1])
        dup = c.post("/patients/new", data={"identifier": mrn, "csrf_token": token})
        assert dup.status_code == 409 and "already exists" in dup.text
        assert mrn in c.get("/patients", params={"q": "marta zup"}).text
        r = c.post(f"/patients/{pid}/delete", data={"csrf_token": token})
        assert r.status_code == 303
        assert "0 patients" in c.get("/patients", params={"q": mrn}).text
        assert c.get(f"/patients/{pid}").status_code == 404
    with live_server.browser_client("admin", ADMIN_PASSWORD) as adm:
        assert "0 patients" in adm.get("/patients", params={"q": mrn}).text
        listed = adm.get("/patients", params={"q": mrn, "deleted": "true"}).text
        assert mrn in listed and "deleted" in listed
        page = adm.get(f"/patients/{pid}")
        assert page.status_code == 200 and "Restore patient" in page.text
        audit = adm.get("/admin/audit").text
        assert "patient.delete" in audit and "patient.create" in audit
        assert "Marta" not in audit and mrn not in audit  # ids only, no patient data
        token = csrf_from(page.text)
        assert adm.post(f"/patients/{pid}/restore", data={"csrf_token": token}).status_code == 303
    with live_server.browser_client() as c:
        assert c.get(f"/patients/{pid}").status_code == 200
        assert c.get("/admin/audit").status_code == 403


def test_researcher_pages(live_server: LiveServer) -> None:
    with live_server.browser_client("res") as c:
        assert c.get("/").headers["location"] == "/analyses"
        assert c.get("/patients").status_code == 403
        form = c.get("/analyses/new").text
        assert 'name="identifier"' not in form and "without patient data" in form
        r = _new_analysis(c, HIP_A, identifier="SHOULD-BE-IGNORED")
        assert r.status_code == 303
        data = json.loads(c.get(r.headers["location"] + "/export.json").text)
        assert data["patient_id"] is None
        listing = c.get("/analyses")
        assert listing.status_code == 200 and f'href="/analyses/{data["id"]}"' in listing.text
        assert c.get(r.headers["location"] + "/export.xml").status_code == 422


def test_bad_inputs_never_500(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/analyses/new").text)
        for path in ("/analyses/0", "/analyses/99999999999999999999", "/analyses/abc",
                     "/patients/-1", "/analyses/new?patient_id=abc",
                     "/analyses/new?previous_id=99999", "/patients?page=0",
                     "/nowhere", "/analyses/1/report.pdf?x=%00"):
            assert c.get(path).status_code in (404, 422, 200), path
        for data in ({"l_mm": "1e999"}, {"l_mm": "nan"}, {"ce_deg": "inf"},
                     {"previous_id": "99999999999999999999"}, {"patient_id": "x"},
                     {"l_mm": "\x00"}, {"birth_date": "0000-00-00", "identifier": "z"}):
            r = c.post("/analyses/new", data={**_form(HIP_A, token), **data})
            assert r.status_code in (303, 404, 422), (data, r.status_code)


_FORM_FIELDS = ["c_mm", "h_mm", "z_mm", "x_mm", "l_mm", "r_mm", "ce_deg", "weight_kg",
                "necrosis_theta_deg", "necrosis_phi_deg", "necrosis_size_deg", "identifier",
                "birth_date", "sex", "side", "patient_id", "previous_id"]


def test_random_form_input_never_500(live_server: LiveServer) -> None:
    from hypothesis import given, settings
    from hypothesis import strategies as st

    text = st.one_of(
        st.text(st.characters(exclude_categories=("Cs",)), max_size=12),
        st.floats(allow_nan=True, allow_infinity=True).map(str),
        st.integers(-10**20, 10**20).map(str),
    )
    with live_server.browser_client() as c:
        token = csrf_from(c.get("/analyses/new").text)

        @settings(max_examples=40, deadline=None, database=None)
        @given(st.dictionaries(st.sampled_from(_FORM_FIELDS), text, max_size=8))
        def post(changes: dict[str, str]) -> None:
            data = {**_form(HIP_A, token), **changes}
            r = c.post("/analyses/new", data=data)
            assert r.status_code in (303, 404, 422), (changes, r.status_code, r.text[-300:])

        post()


def test_necrosis_outside_model_is_explained(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        r = _new_analysis(c, {**HIP_A, "necrosis": {"theta_deg": 22, "phi_deg": 180,
                                                    "size_deg": 28}})
        assert r.status_code == 303
        page = c.get(r.headers["location"]).text
        assert 'id="necrosis-invalid"' in page and "beyond the acetabular rim" in page
        assert "3582" in page  # the intact results are still given
        assert 'id="drawing-necrosis"' not in page


def _written_ahead(server: LiveServer, analysis_id: int, wait_s: float) -> bool:
    """Whether the server logs within ``wait_s`` that it wrote the PDF ahead."""
    assert server.log_path is not None
    deadline = time.monotonic() + wait_s
    while True:
        for line in server.log_path.read_text(errors="replace").splitlines():
            if line.startswith("{"):
                entry = json.loads(line)
                if (entry.get("msg") == "report written ahead"
                        and entry.get("analysis_id") == analysis_id):
                    return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)


def test_the_result_page_has_its_pdf_written_ahead(live_server: LiveServer) -> None:
    """The server's report worker writes the PDF of a result page that was opened (the
    wiring: templates, static files, a session of its own); the button then gets it."""
    with live_server.browser_client() as c:
        r = _new_analysis(c, {**HIP_A, "ce_deg": 33.3})
        assert r.status_code == 303
        page = r.headers["location"]
        aid = int(page.rsplit("/", 1)[1])
        # a view while an earlier test's prefetch is still under way queues nothing (one
        # at a time): look again, as a clinician who reloads (not a timing assertion)
        for _ in range(24):
            assert c.get(page).status_code == 200
            if _written_ahead(live_server, aid, wait_s=5.0):
                break
        else:
            pytest.fail("the report worker never wrote the PDF ahead")
        pdf = c.get(f"{page}/report.pdf")
    assert pdf.status_code == 200 and pdf.content.startswith(b"%PDF")
