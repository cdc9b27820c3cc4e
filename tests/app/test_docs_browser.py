"""/docs (Swagger UI) and /redoc render in Debian's chromium with every request that
does not go to the server blocked: the API documentation needs no internet."""

from __future__ import annotations

from typing import Any

import pytest

from tests.conftest import LiveServer

pytestmark = pytest.mark.browser


@pytest.mark.parametrize("path", ["/docs", "/redoc"])
def test_api_docs_render_offline(live_server: LiveServer, chromium_browser: Any,
                                 path: str) -> None:
    from playwright.sync_api import expect

    context = chromium_browser.new_context()
    blocked: list[str] = []

    def only_the_server(route: Any) -> None:
        url = route.request.url
        if url.startswith(live_server.url + "/") or url.startswith(("data:", "blob:")):
            route.continue_()
        else:
            blocked.append(url)
            route.abort()

    context.route("**/*", only_the_server)
    page = context.new_page()
    page.set_default_timeout(20_000)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    # the page's policy may refuse a vendor's logo; it must not refuse the page's own code
    refused: list[str] = []
    page.on("console", lambda m: refused.append(m.text)
            if "Content Security Policy" in m.text and "script" in m.text else None)
    try:
        page.goto(live_server.url + path)
        if path == "/docs":
            op = page.locator(".opblock.opblock-post", has_text="/api/v1/compute").first
            expect(op).to_be_visible()
            expect(page.locator(".opblock").first).to_be_visible()
        else:
            expect(page.locator("redoc [data-section-id^='tag/']").first).to_be_attached()
            expect(page.get_by_text("/api/v1/compute").first).to_be_attached()
        # nothing tried to leave the server (the policy stops ReDoc's CDN logo)
        assert blocked == [], blocked
        assert errors == [] and refused == [], (errors, refused)
    finally:
        context.close()
