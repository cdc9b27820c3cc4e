"""Administration in Debian's chromium (Playwright), on SQLite and PostgreSQL: an
administrator creates an account, its user logs in with the one-time password, is held
on the password page until a password passing the policy is chosen, then works."""

from __future__ import annotations

import re
import secrets
from typing import Any

import pytest

from tests.conftest import ADMIN_PASSWORD, LiveServer

pytestmark = pytest.mark.browser


def _login(page: Any, url: str, username: str, password: str) -> None:
    page.goto(url + "/login")
    page.fill("#username", username)
    page.fill("#password", password)
    page.click("button[type=submit]")


def test_admin_creates_user_who_must_change_password(live_server: LiveServer,
                                                     chromium_browser: Any) -> None:
    from playwright.sync_api import expect

    name = f"ward-{secrets.token_hex(3)}"
    errors: list[str] = []
    admin_ctx = chromium_browser.new_context()
    user_ctx = chromium_browser.new_context()
    try:
        adm = admin_ctx.new_page()
        adm.set_default_timeout(20_000)
        adm.on("pageerror", lambda e: errors.append(str(e)))
        _login(adm, live_server.url, "admin", ADMIN_PASSWORD)
        adm.click("header nav >> text=Users")
        expect(adm).to_have_url(re.compile(r"/admin/users$"))
        adm.fill("#username", name)
        adm.select_option("#role", "clinician")
        adm.click("#create-user")
        expect(adm.locator("h1")).to_have_text("Account created")
        one_time = adm.locator("#one-time-secret").inner_text().strip()
        assert len(one_time) >= 12
        adm.click("text=Back to the users")
        row = adm.locator("#users tr", has_text=name)
        expect(row).to_contain_text("clinician")
        expect(row).to_contain_text("one-time password")

        page = user_ctx.new_page()
        page.set_default_timeout(20_000)
        page.on("pageerror", lambda e: errors.append(str(e)))
        _login(page, live_server.url, name, one_time)
        expect(page).to_have_url(re.compile(r"/account/password$"))
        expect(page.locator(".alert")).to_contain_text("one-time password")
        page.goto(live_server.url + "/patients")  # other pages are closed until changed
        expect(page).to_have_url(re.compile(r"/account/password$"))

        def choose(new: str) -> None:
            page.fill("#current_password", one_time)
            page.fill("#new_password", new)
            page.fill("#new_password_again", new)
            page.click("button:has-text('Change password')")

        for weak, rule in (("Abc-123", "at least 10 characters"),
                           (f"{name}-2026", "must not contain the user name"),
                           ("password1234", "common or easily guessed")):
            choose(weak)
            expect(page.locator("#new_password-error")).to_contain_text(rule)
            expect(page.locator("#new_password")).to_have_attribute("aria-invalid", "true")
        choose("orchid-lantern-9")
        expect(page.locator("#password-changed")).to_be_visible()
        page.click("text=Continue")
        expect(page).to_have_url(re.compile(r"/patients$"))
        expect(page.locator("h1")).to_have_text("Patients")
        expect(page.locator("header nav")).not_to_contain_text("Users")  # not an admin

        adm.reload()
        row = adm.locator("#users tr", has_text=name)
        expect(row).not_to_contain_text("one-time password")
        expect(row).not_to_contain_text("–")  # a last login is shown now
        assert errors == []
    finally:
        admin_ctx.close()
        user_ctx.close()
