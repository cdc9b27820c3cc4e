"""Content-Security-Policy on every page (issue 12 part 6), checked in chromium: the
result page with the 3D viewer, the form with the schematic, /docs and /help report no
CSP violation; HSTS only when configured."""

from __future__ import annotations

import secrets
from typing import Any

import httpx
import pytest

from tests.conftest import HIP_A, PASSWORD, LiveServer

pytestmark = pytest.mark.browser

_LISTEN = """() => { window.__csp = [];
  document.addEventListener('securitypolicyviolation',
    e => window.__csp.push(e.violatedDirective + ' ' + e.blockedURI)); }"""


def test_pages_carry_csp_and_no_hsts_by_default(live_server: LiveServer) -> None:
    r = httpx.get(live_server.url + "/login")
    assert "script-src 'self';" in r.headers["content-security-policy"]
    assert "strict-transport-security" not in r.headers
    docs = httpx.get(live_server.url + "/docs")
    assert "sha256-" in docs.headers["content-security-policy"]  # its own policy kept


def test_no_csp_violation_in_the_browser(live_server: LiveServer,
                                         chromium_browser: Any) -> None:
    with live_server.api() as c:
        pid = c.post("/api/v1/patients", json={"identifier": f"CSP-{secrets.token_hex(3)}",
                                               "name": "Ana"}).json()["id"]
        aid = c.post(f"/api/v1/patients/{pid}/analyses", json=HIP_A).json()["id"]
    context = chromium_browser.new_context()
    page = context.new_page()
    messages: list[str] = []
    page.on("console", lambda m: messages.append(m.text))
    # requests still open, named in a failure (a wait that times out says what it waited on)
    pending: dict[Any, str] = {}
    page.on("request", lambda r: pending.__setitem__(r, r.url))
    page.on("requestfinished", lambda r: pending.pop(r, None))
    page.on("requestfailed", lambda r: pending.pop(r, None))
    page.add_init_script(_LISTEN.replace("() => {", "(() => {", 1) + ")()")
    try:
        page.goto(live_server.url + "/login")
        page.fill("#username", "clin")
        page.fill("#password", PASSWORD)
        page.click("button[type=submit]")
        page.wait_for_url("**/patients")
        for path in (f"/analyses/{aid}", f"/analyses/new?patient_id={pid}", "/docs", "/help",
                     f"/analyses/{aid}/report", f"/patients/{pid}"):
            # goto waits for the load event (frames and images included); the result
            # page is read once its 3D viewer has drawn the sphere, so everything the
            # viewer's client loads and injects while starting up has been checked
            assert page.goto(live_server.url + path).status == 200, path
            if path == f"/analyses/{aid}":
                # (a frame out of view is not rendered)
                page.locator("iframe#viewer-frame").scroll_into_view_if_needed()
                try:
                    page.wait_for_selector("#viewer-embed.viewer-ready", state="attached",
                                           timeout=90_000)
                except Exception as exc:
                    raise AssertionError(f"{path}: viewer not drawn; open requests: "
                                         f"{sorted(pending.values())}") from exc
            page.wait_for_timeout(500)
            seen = page.evaluate("window.__csp")
            assert seen == [], (path, seen)
        frames = [f.url for f in page.frames]
    finally:
        context.close()
    assert not [m for m in messages if "Content Security Policy" in m], messages
    assert frames
