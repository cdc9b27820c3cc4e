"""The clinician's path in Debian's chromium (Playwright): login → patient → form →
result → report → PDF download, on SQLite and PostgreSQL."""

from __future__ import annotations

import io
import re
import secrets
from typing import Any

import pytest
from pypdf import PdfReader

from tests.conftest import HIP_A, PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def test_login_patient_form_result_report_pdf(live_server: LiveServer,
                                              chromium_browser: Any) -> None:
    from playwright.sync_api import expect

    context = chromium_browser.new_context(accept_downloads=True)
    page = context.new_page()
    page.set_default_timeout(20_000)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    try:
        page.goto(live_server.url + "/")
        expect(page).to_have_url(re.compile(r"/login"))
        page.fill("#username", "clin")
        page.fill("#password", PASSWORD)
        page.click("button[type=submit]")
        expect(page).to_have_url(re.compile(r"/patients$"))

        # a new patient
        mrn = f"PW-{secrets.token_hex(4)}"
        page.click("text=New patient")
        page.fill("#identifier", mrn)
        page.fill("#name", "Mojca Kos")
        page.select_option("#sex", "female")
        page.fill("#birth_date", "1958-07-21")
        page.select_option("#side", "right")
        page.click("button:has-text('Create patient')")
        expect(page.locator("h1")).to_contain_text(mrn)

        # the form: the schematic highlights the focused parameter
        page.click("text=New analysis >> nth=-1")
        expect(page.locator("legend", has_text="2 · Hip parameters")).to_be_visible()
        page.focus("#c_mm")
        expect(page.locator("#dim-c_mm")).to_have_class(re.compile(r"\bactive\b"))
        page.focus("#ce_deg")
        expect(page.locator("#dim-ce_deg")).to_have_class(re.compile(r"\bactive\b"))
        expect(page.locator("#dim-c_mm")).not_to_have_class(re.compile(r"\bactive\b"))
        page.click("#dim-h_mm text")  # clicking a dimension focuses its field
        assert page.evaluate("document.activeElement.id") == "h_mm"

        # a typo is reported inline, the form keeps the values
        for name, value in HIP_A.items():
            page.fill(f"#{name}", str(value))
        page.fill("#c_mm", "609")
        page.click("#compute")
        expect(page.locator("#c_mm-error")).to_contain_text("between 20 and 120 mm")
        expect(page.locator("#l_mm")).to_have_value("199.1")
        page.fill("#c_mm", "60.9")
        page.click("#compute")

        # the result page
        expect(page).to_have_url(re.compile(r"/analyses/\d+$"))
        results = page.locator("#results")
        expect(results.locator("tr[data-key=R_bw] td.num").first).to_have_text("2.77")
        pmax = results.locator("tr[data-key=pmax_bw] td.num").first.inner_text()
        assert abs(float(pmax) - 3582) <= 15  # published 3595 m⁻² (spec section 9)
        expect(results.locator("tr[data-key=pmax_mpa] td.num").first).to_have_text("2.46")
        expect(page.locator("#reading")).to_contain_text("at risk")
        expect(page.locator("#reading")).to_contain_text("2 MPa")
        expect(page.locator("#drawing-intact svg")).to_be_visible()
        analysis_url = page.url

        # printable report, print stylesheet
        page.click("#report-link")
        expect(page.locator("h1")).to_contain_text("report")
        expect(page.locator("body")).to_contain_text(mrn)
        page.emulate_media(media="print")
        assert not page.locator("nav.noprint").is_visible()
        page.emulate_media(media="screen")

        # PDF download
        page.goto(analysis_url)
        with page.expect_download() as info:
            page.click("#pdf-link")
        download = info.value
        assert download.suggested_filename.endswith(".pdf")
        data = open(download.path(), "rb").read()
        text = "".join(p.extract_text() for p in PdfReader(io.BytesIO(data)).pages)
        assert "2.77" in text and pmax in text and mrn in text

        # JSON save
        with page.expect_download() as info:
            page.click("#json-link")
        assert b'"R_bw"' in open(info.value.path(), "rb").read()

        # a correction: the old result page carries the superseded banner
        page.click("#change-link")
        page.fill("#ce_deg", "30")
        page.click("#compute")
        expect(page).to_have_url(re.compile(r"/analyses/\d+$"))
        new_id = page.url.rsplit("/", 1)[1]
        expect(page.locator("#corrects-note")).to_contain_text("32.0 → 30.0")
        page.goto(analysis_url)
        banner = page.locator("#superseded-banner")
        expect(banner).to_be_visible()
        expect(banner).to_contain_text(f"Superseded by analysis #{new_id} of")
        assert errors == []
    finally:
        context.close()
