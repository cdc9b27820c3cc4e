"""Phones and tablets (issue 9): at 390 px and 768 px every page of the clinician's path
fits the screen (no horizontal scroll), the menu collapses and the form can be sent."""

from __future__ import annotations

import re
import secrets
from typing import Any

import pytest

from tests.conftest import HIP_A, PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def _fits(page: Any, where: str) -> None:
    width = page.evaluate("document.documentElement.scrollWidth")
    viewport = page.evaluate("window.innerWidth")
    assert width <= viewport, f"{where}: {width} px wide in a {viewport} px viewport"


@pytest.mark.parametrize("width", [390, 768])
def test_clinician_path_fits_the_screen(live_server: LiveServer, chromium_browser: Any,
                                        width: int) -> None:
    from playwright.sync_api import expect

    from app.core.db import Database
    from app.services.users import create_user

    # a new account with a generated one-time password, as an administrator makes it
    username = f"mobile{width}{secrets.token_hex(2)}"
    db = Database(live_server.database_url)
    with db.session() as s:
        _, one_time = create_user(s, username=username, role="clinician")
        s.commit()
    db.dispose()
    context = chromium_browser.new_context(viewport={"width": width, "height": 844},
                                           has_touch=True, is_mobile=width < 700)
    page = context.new_page()
    page.set_default_timeout(20_000)
    try:
        page.goto(live_server.url + "/login")
        _fits(page, "login")
        page.fill("#username", username)
        page.fill("#password", one_time)
        page.click("button[type=submit]")
        expect(page).to_have_url(re.compile(r"/account/password$"))  # forced change
        _fits(page, "forced password change")
        page.fill("#current_password", one_time)
        page.fill("#new_password", PASSWORD + "-kestrel")
        page.fill("#new_password_again", PASSWORD + "-kestrel")
        page.locator("button:has-text('Change password')").click(trial=True)
        page.click("button:has-text('Change password')")
        expect(page.locator("#password-changed")).to_be_visible()
        page.goto(live_server.url + "/patients")
        expect(page).to_have_url(re.compile(r"/patients$"))
        _fits(page, "patients")
        if width < 700:  # the menu is collapsed behind a button
            links = page.locator("header.top nav a[href='/analyses']")
            expect(links).to_be_hidden()
            page.click("#menu-toggle")
            expect(links).to_be_visible()
            page.click("#menu-toggle")
        mrn = f"MOB-{secrets.token_hex(4)}"
        page.goto(live_server.url + "/patients/new")
        _fits(page, "new patient")
        page.fill("#identifier", mrn)
        page.click("button:has-text('Create patient')")
        expect(page.locator("h1")).to_contain_text(mrn)
        _fits(page, "patient")
        page.click("text=New analysis >> nth=-1")
        _fits(page, "form")
        for name, value in HIP_A.items():
            page.fill(f"#{name}", str(value))
        # the button is reachable and not covered by another element
        page.locator("#compute").scroll_into_view_if_needed()
        page.click("#compute", trial=True)
        page.click("#compute")
        expect(page).to_have_url(re.compile(r"/analyses/\d+$"))
        expect(page.locator("#reading")).to_contain_text("at risk")
        _fits(page, "result")
        viewer = page.locator("#viewer iframe, #viewer .viewer-frame").first
        if viewer.count():
            box = viewer.bounding_box()
            assert box is not None and box["width"] <= width
        page.click("#report-link")
        _fits(page, "report")
        page.goto(live_server.url + "/analyses")
        _fits(page, "analyses")
        page.goto(live_server.url + "/account/password")
        _fits(page, "password")
    finally:
        context.close()
