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


# --- every page at both widths (issue 19) -------------------------------------------

#: Chromium with software WebGL (SwiftShader), so that the 3D viewer draws its scene and
#: sends its controls, as in tests/app/test_viewer_browser.py.
WEBGL_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync"]

#: A batch file of two hips (hip A and a wider pelvis), two groups.
BATCH_CSV = ("identifier,group,l_mm,c_mm,h_mm,z_mm,x_mm,r_mm,ce_deg,weight_kg\n"
             "B-1,a,199.1,60.9,143.1,60.6,17.4,22.5,32,70\n"
             "B-2,b,205.0,62.0,140.0,62.0,18.0,24.0,28,80\n")


@pytest.fixture(scope="module")
def stored(live_server: LiveServer) -> dict[str, int]:
    """A patient with an analysis (with a necrosis) and an analysis without a patient."""
    from tests.conftest import HIP_A_NECROSIS

    with live_server.api("admin") as c:
        p = c.post("/api/v1/patients", json={
            "identifier": f"WALK-{secrets.token_hex(3)}", "name": "Walk Er",
            "sex": "female", "birth_date": "1970-01-02", "side": "left"})
        assert p.status_code == 201, p.text
        a = c.post(f"/api/v1/patients/{p.json()['id']}/analyses", json=HIP_A_NECROSIS)
        assert a.status_code == 201, a.text
        b = c.post("/api/v1/analyses", json=HIP_A)
        assert b.status_code == 201, b.text
        later = c.post(f"/api/v1/patients/{p.json()['id']}/analyses", json=HIP_A)
        assert later.status_code == 201, later.text
    return {"patient": p.json()["id"], "analysis": a.json()["id"],
            "anonymous": b.json()["id"], "later": later.json()["id"]}


def _pages(ids: dict[str, int]) -> list[str]:
    p, a, b = ids["patient"], ids["analysis"], ids["anonymous"]
    return ["/", "/patients", "/patients/new", f"/patients/{p}", f"/patients/{p}/edit",
            f"/analyses/compare?a={a}&b={ids['later']}", "/analyses",
            "/analyses/new", f"/analyses/new?patient_id={p}",
            f"/analyses/new?previous_id={a}", f"/analyses/{a}", f"/analyses/{a}/report",
            f"/analyses/{b}", f"/analyses/{b}/report", "/account/password", "/research",
            "/research/nomograms", f"/research/nomograms?analysis={a}",
            "/research/muscles", f"/research/muscles?analysis={a}", "/research/cup",
            "/research/activity", "/batch", "/validation", "/help", "/help/models",
            "/admin/users", "/admin/api-keys", "/admin/audit", f"/viewer/analyses/{a}",
            f"/viewer/analyses/{a}/muscles"]


def _admin_page(browser: Any, live_server: LiveServer, width: int) -> tuple[Any, Any]:
    from tests.conftest import ADMIN_PASSWORD

    context = browser.new_context(viewport={"width": width, "height": 844},
                                  has_touch=True, is_mobile=width < 700)
    page = context.new_page()
    page.set_default_timeout(120_000)  # the muscle study is computed on first visit
    page.goto(live_server.url + "/login")
    page.fill("#username", "admin")
    page.fill("#password", ADMIN_PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_url(lambda url: "/login" not in url)
    return context, page


@pytest.mark.parametrize("width", [390, 768])
def test_every_page_fits_the_screen(live_server: LiveServer, chromium_browser: Any,
                                    stored: dict[str, int], width: int,
                                    tmp_path: Any) -> None:
    context, page = _admin_page(chromium_browser, live_server, width)
    try:
        too_wide = []
        for path in _pages(stored):
            r = page.goto(live_server.url + path, wait_until="load")
            assert r is not None and r.status == 200, f"{path}: {r and r.status}"
            width_now = page.evaluate("document.documentElement.scrollWidth")
            if width_now > width:
                too_wide.append(f"{path}: {width_now} px")
        # the result pages of the research forms
        for path in ("/research/cup", "/research/activity"):
            page.goto(live_server.url + path)
            page.click("button[name=example]")
            page.wait_for_load_state("load")
            if page.evaluate("document.documentElement.scrollWidth") > width:
                too_wide.append(f"{path} (results)")
        csv = tmp_path / "hips.csv"
        csv.write_text(BATCH_CSV)
        page.goto(live_server.url + "/batch")
        page.set_input_files("#file", str(csv))
        page.click("#batch-form button[type=submit]")
        # the results (batch.js uploads and then shows the server's page)
        page.locator("#summary").wait_for()
        assert "2 ok" in page.locator("#summary").inner_text()
        if page.evaluate("document.documentElement.scrollWidth") > width:
            too_wide.append("/batch (results)")
        assert not too_wide, f"wider than the {width} px viewport: {too_wide}"
    finally:
        context.close()


@pytest.mark.parametrize("width", [390, 768])
def test_schematic_stays_next_to_the_field(live_server: LiveServer, chromium_browser: Any,
                                           stored: dict[str, int], width: int) -> None:
    """On one column the schematic stays on screen above the field being typed, with
    that field's dimension highlighted."""
    context, page = _admin_page(chromium_browser, live_server, width)
    try:
        page.goto(live_server.url + f"/analyses/new?patient_id={stored['patient']}")
        for name in ("l_mm", "ce_deg", "weight_kg"):
            page.focus(f"#{name}")
            page.keyboard.type("1")
            field = page.locator(f"#{name}").bounding_box()
            schematic = page.locator("#schematic").bounding_box()
            assert field is not None and schematic is not None
            assert schematic["y"] >= 0 and schematic["y"] + schematic["height"] <= field["y"]
            assert field["y"] + field["height"] <= 844
            active = page.locator("#schematic .dim.active")
            assert active.count() >= 1
            assert name in (active.first.get_attribute("data-field") or "")
    finally:
        context.close()


def test_nomograms_read_the_starting_point(live_server: LiveServer,
                                           chromium_browser: Any) -> None:
    """First visit, no slider moved: the estimate table and the reading are filled."""
    context, page = _admin_page(chromium_browser, live_server, 390)
    try:
        page.goto(live_server.url + "/research/nomograms")
        cells = page.locator("#nomogram-reading td.num")
        values = [cells.nth(i).inner_text().strip() for i in range(cells.count())]
        assert len(values) == 9 and all(re.fullmatch(r"\d+\.\d+", v) for v in values), values
        assert "Relative difference" in page.locator("#nomogram-difference").inner_text()
        src = page.locator("#chart-J1 img").get_attribute("src") or ""
        assert "l_mm=170" in src  # the chart draws the same path
    finally:
        context.close()


@pytest.mark.parametrize("width", [390, 768])
def test_3d_panel_starts_folded_on_small_screens(live_server: LiveServer,
                                                chromium_browser: Any,
                                                stored: dict[str, int], width: int) -> None:
    """The viewer's control panel opens folded to its bar in the result page's frame on
    a phone and a tablet, the preset views are among its controls, and viser's
    software-WebGL notice is not over the canvas."""
    from tests.conftest import CHROMIUM

    browser = chromium_browser.browser_type.launch(executable_path=CHROMIUM,
                                                   args=WEBGL_ARGS)
    try:
        context, page = _admin_page(browser, live_server, width)
        page.goto(live_server.url + f"/analyses/{stored['analysis']}")
        frame = page.frame_locator("#viewer-frame")
        # the server's controls have come and the panel is folded: the tablet's floating
        # window shows only its bar ("Expand panel"), the phone's bottom sheet keeps its
        # controls but hides them
        page.wait_for_function(
            """() => { const d = document.getElementById('viewer-frame').contentDocument;
                if (!d) return false;
                if (d.querySelector('[aria-label="Expand panel"]')) return true;
                const b = [...d.querySelectorAll('button')].find(
                    (e) => e.textContent.includes('Save image'));
                return !!b && !b.checkVisibility(); }""", timeout=90_000)
        save = frame.locator("button:has-text('Save image')")
        assert save.count() == 0 or not save.first.is_visible()
        # one tap on the bar opens it again, with the preset views
        page.evaluate("""() => { const d = document.getElementById('viewer-frame').contentDocument;
            const c = d.querySelector('[aria-label="Expand panel"]') ||
                [...d.querySelectorAll('div')].find(
                    (e) => e.style.cursor === 'pointer' && e.style.height === '3.5em');
            c.click(); }""")
        for view in ("Front", "Top", "Lateral"):
            frame.locator(f"button:has-text('{view}')").first.wait_for(state="visible")
        notice = frame.locator("text=Software WebGL rendering detected")
        assert notice.count() == 0 or not notice.first.is_visible()
        assert page.evaluate("document.documentElement.scrollWidth") <= width
        context.close()
    finally:
        browser.close()
