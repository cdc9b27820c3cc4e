"""/help, /help/models, the links from the form and the result rows to it, the favicon
and the date hint, over real HTTP."""

from __future__ import annotations

import re
import secrets
from html import unescape

import httpx

from app.web.help import INPUT_HELP
from hipmodel.indices import PEAK_STRESS_THRESHOLD_BW, POPULATION_MEANS
from hipmodel.validation import PARAMETERS
from tests.conftest import HIP_A, LiveServer, csrf_from


def _ids(html: str) -> set[str]:
    return set(re.findall(r'\bid="([^"]+)"', html))


def test_help_needs_login(live_server: LiveServer) -> None:
    r = httpx.get(live_server.url + "/help", follow_redirects=False)
    assert r.status_code in (303, 307) and "/login" in r.headers["location"]


def test_help_has_an_entry_for_every_input_and_result(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        r = c.get("/help")
        assert r.status_code == 200
        html = r.text
        ids = _ids(html)
        # every input of the models, its range taken from PARAMETERS
        for name in INPUT_HELP:
            assert name in ids, name
            p = PARAMETERS[name]
            entry = html[html.index(f'id="{name}"'):]
            entry = entry[:entry.index("</article>")]
            assert f"{p.minimum:g} to {p.maximum:g}" in entry, name
        # the entry of a drawn parameter highlights it, and only it, on the schematic
        ce = html[html.index('id="ce_deg"'):]
        ce = ce[:ce.index("</article>")]
        assert 'class="dim active" id="help-ce_deg-dim-ce_deg"' in ce
        assert ce.count("dim active") == 1
        # every result row of the result table
        for key in ("R_bw", "theta_R_deg", "pole_theta_deg", "pmax_bw", "pmax_mpa",
                    "gradient_index_bw", "gradient_index_mpa_per_m",
                    "functional_angle_deg", "necrosis", "reading", "validity",
                    "references"):
            assert key in ids, key
        text = unescape(html)
        assert f"{PEAK_STRESS_THRESHOLD_BW:g} m⁻²" in text
        assert f"{POPULATION_MEANS['normal']['pmax_bw']:g} m⁻²" in text
        assert "cap_beyond_lateral_rim" in text and "negative_group_tension" in text
        for code in ("weight_bearing_area_too_small", "hole_beyond_rim",
                     "hole_crosses_loaded_border"):  # the core's and the cup's refusals
            assert f'id="domain-{code}"' in html, code
        assert "Wiberg G (1939)" in text
        # ids stay unique although the schematic is drawn many times
        all_ids = re.findall(r'\bid="([^"]+)"', html)
        assert len(all_ids) == len(set(all_ids))
        # citations point at the shipped model documentation, by section
        assert 'href="/help/models#5-clinical-reading"' in html
        doc = c.get("/help/models")
        assert doc.status_code == 200
        assert 'id="5-clinical-reading"' in doc.text
        assert 'src="/help/models/figures/hip_a_top_necrosis.png"' in doc.text
        fig = c.get("/help/models/figures/hip_a_top_necrosis.png")
        assert fig.status_code == 200 and fig.content[:4] == b"\x89PNG"
        assert c.get("/help/models/figures/..%2Fmodels.md").status_code in (404, 422)
        # the menu links the help
        assert '<a href="/help">Help</a>' in c.get("/analyses").text


def test_form_fields_and_result_rows_link_their_help_entry(live_server: LiveServer) -> None:
    with live_server.browser_client() as c:
        help_ids = _ids(c.get("/help").text)
        form = c.get("/analyses/new").text
        fields = re.findall(r'<input id="([a-z_]+)" name="\1" data-dim', form)
        assert len(fields) == 11
        for name in fields:
            assert f'href="/help#{name}"' in form, name
            assert name in help_ids
        token = csrf_from(form)
        r = c.post("/analyses/new", data={**{k: str(v) for k, v in HIP_A.items()},
                                          "csrf_token": token})
        assert r.status_code == 303
        page = c.get(r.headers["location"]).text
        rows = re.findall(r'<tr data-key="([a-z_A-Z]+)"><th scope="row">'
                          r'<a class="help-link" href="/help#([a-z_A-Z]+)"', page)
        assert len(rows) >= 6
        for key, anchor in rows:
            assert key == anchor and anchor in help_ids


def test_favicon_and_birth_date_hint(live_server: LiveServer) -> None:
    r = httpx.get(live_server.url + "/favicon.ico")
    assert r.status_code == 200 and r.headers["content-type"] == "image/x-icon"
    assert r.content[:4] == b"\x00\x00\x01\x00"  # ICO header
    svg = httpx.get(live_server.url + "/static/favicon.svg")
    assert svg.status_code == 200 and "<svg" in svg.text
    with live_server.browser_client() as c:
        page = c.get("/patients/new").text
        assert '<link rel="icon" href="/static/favicon.svg"' in page
        field = page[page.index('id="birth_date"'):]
        field = field[:field.index("</div>")]
        assert 'type="date"' in field and 'min="1890-01-01"' in field
        # a date input shows the browser's own order, so no fixed format is promised
        assert "YYYY" not in field and "calendar" in field
        # a date the browser sends (ISO) is accepted
        mrn = f"HD-{secrets.token_hex(4)}"
        r = c.post("/patients/new", data={"identifier": mrn, "birth_date": "1958-07-21",
                                          "csrf_token": csrf_from(page)})
        assert r.status_code == 303


def test_patient_record_fields_have_help(live_server: LiveServer) -> None:
    from app.services.patients import PatientData

    with live_server.browser_client() as c:
        html = c.get("/help").text
        ids = _ids(html)
        for name, info in PatientData.model_fields.items():
            assert f"patient-{name}" in ids, name
            row = html[html.index(f'id="patient-{name}"'):]
            row = row[:row.index("</tr>")]
            for meta in info.metadata:  # the length limit the service enforces
                if getattr(meta, "max_length", None):
                    assert f"up to {meta.max_length} characters" in row, name
        side = html[html.index('id="patient-side"'):]
        assert "one of left, right" in side[:side.index("</tr>")]
        # every field of the new-patient form links its entry
        form = c.get("/patients/new").text
        for name in ("identifier", "name", "sex", "birth_date", "side"):
            assert f'href="/help#patient-{name}"' in form, name
