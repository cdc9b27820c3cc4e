"""The Edit page of a patient in Chromium (issue 19 part 6), on a phone and a desk: from
the patient page to Edit, a stale submit shows what changed meanwhile and keeps what was
typed, saving again applies it; no horizontal scroll."""

from __future__ import annotations

import re
import secrets
from typing import Any

import pytest

from tests.conftest import PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def _fits(page: Any, where: str) -> None:
    width = page.evaluate("document.documentElement.scrollWidth")
    viewport = page.evaluate("window.innerWidth")
    assert width <= viewport, f"{where}: {width} px wide in a {viewport} px viewport"


@pytest.mark.parametrize("width", [390, 1280])
def test_edit_patient_in_the_browser(live_server: LiveServer, chromium_browser: Any,
                                     width: int) -> None:
    from playwright.sync_api import expect

    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={
            "identifier": f"BRW-{secrets.token_hex(4)}", "name": "Ana Novak",
            "side": "left"}).json()["id"]
    context = chromium_browser.new_context(viewport={"width": width, "height": 844},
                                           has_touch=width < 700, is_mobile=width < 700)
    page = context.new_page()
    page.set_default_timeout(20_000)
    try:
        page.goto(live_server.url + "/login")
        page.fill("#username", "clin")
        page.fill("#password", PASSWORD)
        page.click("button[type=submit]")
        page.goto(f"{live_server.url}/patients/{pid}")
        _fits(page, "patient")
        page.click("#patient-edit-link")
        expect(page).to_have_url(re.compile(rf"/patients/{pid}/edit$"))
        _fits(page, "edit")
        page.fill("#name", "Ana Kovač")
        page.fill("#notes", "seen in clinic B")
        with live_server.api() as c:  # someone else, meanwhile
            assert c.patch(f"/api/v1/patients/{pid}", json={"side": "right"}).status_code \
                == 200
        page.click("#save-patient")
        expect(page.locator("#edit-stale")).to_be_visible()
        expect(page.locator("#edit-meanwhile tr[data-field=side]")).to_contain_text("right")
        expect(page.locator("#name")).to_have_value("Ana Kovač")
        expect(page.locator("#notes")).to_have_value("seen in clinic B")
        expect(page.locator("#side")).to_have_value("left")  # as typed (not yet saved)
        _fits(page, "stale edit")
        page.select_option("#side", "right")
        page.click("#save-patient")
        expect(page).to_have_url(re.compile(rf"/patients/{pid}$"))
        expect(page.locator("dl.facts")).to_contain_text("Ana Kovač")
        expect(page.locator("dl.facts")).to_contain_text("seen in clinic B")
    finally:
        context.close()
