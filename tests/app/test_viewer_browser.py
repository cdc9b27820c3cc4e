"""The 3D viewer in Debian's chromium (SwiftShader WebGL): the coloured sphere is drawn.

Skipped when chromium is missing, unless HIPSTRESS_REQUIRE_BROWSER is set (then it fails),
through the conftest's ``chromium_browser``.
"""

from __future__ import annotations

import io
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.app.viewer_support import PASSWORD, LiveApp, live_app
from tests.conftest import CHROMIUM

# WebGL in software: the page renders the sphere with SwiftShader. One database backend
# is enough here (the websocket tests run on both).
pytestmark = [pytest.mark.browser,
              pytest.mark.parametrize("backend", ["sqlite"], scope="session")]

ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "var" / "test-artifacts"


@pytest.fixture(scope="module")
def live(live_server: Any) -> LiveApp:
    return live_app(live_server)


@pytest.fixture(scope="module")
def browser(chromium_browser: Any) -> Iterator[Any]:
    """A second chromium with WebGL flags, from the session's Playwright instance (the
    conftest's ``chromium_browser`` skips, or fails when required, without chromium)."""
    b = chromium_browser.browser_type.launch(executable_path=CHROMIUM, args=ARGS)
    try:
        yield b
    finally:
        b.close()


def viridis_fraction(png: bytes) -> tuple[float, float, float]:
    """Fractions of strongly saturated pixels with viridis hues, and of its two ends.

    Returns (all viridis-like, yellow–green end, blue–teal end). Red and orange (pole
    marker, force arrow) and the greys of the page and unloaded surface do not count.
    """
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float) / 255.0
    mx, mn = rgb.max(-1), rgb.min(-1)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    d = np.maximum(mx - mn, 1e-9)
    hue = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2,
                                                         (r - g) / d + 4)) * 60.0
    strong = (sat > 0.45) & (mx > 0.2)
    viridis = strong & (hue >= 45) & (hue <= 300)
    yellow_green = strong & (hue >= 45) & (hue < 130)
    blue_teal = strong & (hue >= 150) & (hue <= 300)
    n = rgb.shape[0] * rgb.shape[1]
    return viridis.sum() / n, yellow_green.sum() / n, blue_teal.sum() / n


def _login(page: Any, base_url: str) -> None:
    page.goto(f"{base_url}/login")
    page.fill("input[name=username]", "clin")
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit], input[type=submit]")
    page.wait_for_load_state()
    assert "/login" not in page.url


def _wait_for_sphere(shoot: Any, page: Any, name: str) -> tuple[bytes, tuple[float, ...]]:
    """Screenshots until the graded map is on screen (or a minute has passed)."""
    shot = b""
    fractions: tuple[float, ...] = (0.0, 0.0, 0.0)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        shot = shoot()
        fractions = viridis_fraction(shot)
        if fractions[1] > 0.005 and fractions[2] > 0.005:
            break
        page.wait_for_timeout(500)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / name).write_bytes(shot)
    return shot, fractions


@contextmanager
def _logged_in_page(browser: Any, live: LiveApp, **context_args: Any) -> Iterator[Any]:
    """A page of a fresh browser context, logged in as the clinician."""
    context = browser.new_context(**context_args)
    try:
        page = context.new_page()
        _login(page, live.base_url)
        yield page
    finally:
        context.close()


def _assert_graded_map(fractions: tuple[float, ...]) -> None:
    total, yellow_green, blue_teal = fractions
    assert total > 0.03, f"no coloured sphere on screen: {fractions}"
    assert yellow_green > 0.005 and blue_teal > 0.005, f"not a graded map: {fractions}"


def test_viewer_page_shows_the_coloured_sphere(live: LiveApp, browser: Any) -> None:
    with _logged_in_page(browser, live, viewport={"width": 1100, "height": 800},
                         accept_downloads=True) as page:
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        # a hip without necrosis: the whole graded map of the intact head
        page.goto(f"{live.base_url}/viewer/analyses/{live.other_analysis_id}")
        page.wait_for_selector("canvas", timeout=60_000)
        # The scene arrives over the relay after the page; wait until the controls are
        # there and the sphere is drawn (WebGL in software can take a few seconds).
        page.get_by_text("Mesh resolution").first.wait_for(timeout=60_000)
        _assert_graded_map(_wait_for_sphere(page.screenshot, page, "viewer-sphere.png")[1])
        assert not errors, errors

        # "Save image" renders the view in the browser and downloads a PNG.
        with page.expect_download(timeout=60_000) as info:
            page.get_by_role("button", name="Save image (PNG)").click()
        download = info.value
        path = download.path()
        assert path is not None
        data = Path(path).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert download.suggested_filename.endswith(".png")
        assert viridis_fraction(data)[0] > 0.03
        # the saved picture carries its legend and record in a white band below the view
        from PIL import Image

        img = np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=int)
        band = img[-img.shape[0] // 8:]
        assert (band > 245).all(axis=2).mean() > 0.6  # white background
        assert (band < 60).all(axis=2).sum() > 200  # dark text on it


def test_result_page_embeds_the_viewer(live: LiveApp, browser: Any) -> None:
    with _logged_in_page(browser, live, viewport={"width": 1200, "height": 1000}) as page:
        page.goto(f"{live.base_url}/analyses/{live.analysis_id}")
        frame_el = page.locator("iframe#viewer-frame")
        frame_el.scroll_into_view_if_needed()
        frame = page.frame_locator("iframe#viewer-frame")
        frame.locator("canvas").first.wait_for(timeout=60_000)
        frame.get_by_text("Mesh resolution").first.wait_for(timeout=60_000)
        # the necrosis toggle is offered for this hip (it opens on the necrotic head:
        # test_viewer_ws checks the scene it sends)
        frame.get_by_text("Show", exact=True).first.wait_for(timeout=10_000)
        # the graded map of a hip without necrosis
        page.goto(f"{live.base_url}/analyses/{live.other_analysis_id}")
        frame_el = page.locator("iframe#viewer-frame")
        frame_el.scroll_into_view_if_needed()
        page.frame_locator("iframe#viewer-frame").locator("canvas").first.wait_for(
            timeout=60_000)
        _assert_graded_map(
            _wait_for_sphere(frame_el.screenshot, page, "result-page-viewer.png")[1])


def test_static_scene_file_plays_in_the_bundled_client(live: LiveApp, browser: Any) -> None:
    with _logged_in_page(browser, live, viewport={"width": 1000, "height": 750}) as page:
        page.goto(f"{live.base_url}/viewer/analyses/{live.other_analysis_id}/static")
        assert "playbackPath=" in page.url
        page.wait_for_selector("canvas", timeout=60_000)
        _assert_graded_map(_wait_for_sphere(page.screenshot, page, "static-scene.png")[1])


def test_viewer_page_without_login_shows_no_scene(live: LiveApp, browser: Any) -> None:
    context = browser.new_context()
    page = context.new_page()
    try:
        page.goto(f"{live.base_url}/viewer/analyses/{live.analysis_id}")
        assert "/login" in page.url
        assert page.locator("canvas").count() == 0
    finally:
        context.close()


def muscle_view_colours(png: bytes) -> dict[str, float]:
    """Fractions of the screenshot in the colours of the musculoskeletal scene: the ivory
    bones, the force-coloured tubes (plasma: violet–magenta, orange–yellow) and the
    green R arrow (a hue plasma never takes). Lit surfaces vary in brightness, so hues
    and saturation are used."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float) / 255.0
    mx, mn = rgb.max(-1), rgb.min(-1)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    d = np.maximum(mx - mn, 1e-9)
    hue = np.where(mx == r, ((g - b) / d) % 6, np.where(mx == g, (b - r) / d + 2,
                                                         (r - g) / d + 4)) * 60.0
    n = rgb.shape[0] * rgb.shape[1]
    # ivory: a warm, weakly saturated light colour (the page is neutral white/grey)
    bone = (hue >= 25) & (hue <= 60) & (sat > 0.06) & (sat < 0.35) & (mx > 0.3)
    violet = (hue >= 250) & (hue <= 330) & (sat > 0.35) & (mx > 0.15)
    orange = (hue >= 10) & (hue < 70) & (sat > 0.6) & (mx > 0.4)
    green = (hue >= 100) & (hue <= 160) & (sat > 0.5) & (mx > 0.2)
    return {"bone": bone.sum() / n, "violet": violet.sum() / n, "orange": orange.sum() / n,
            "green": green.sum() / n}


def test_muscle_view_shows_bones_tubes_and_the_force_arrow(live: LiveApp,
                                                           browser: Any) -> None:
    from playwright.sync_api import expect

    with _logged_in_page(browser, live, viewport={"width": 1100, "height": 800}) as page:
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(f"{live.base_url}/viewer/analyses/{live.analysis_id}/muscles"
                  "?model=27&criterion=F3")
        page.wait_for_selector("canvas", timeout=60_000)
        page.get_by_text("Pelvis opacity").first.wait_for(timeout=60_000)
        page.get_by_text("CC BY 3.0").first.wait_for(timeout=60_000)
        seen = _wait_for_colours(page, lambda c: min(c.values()) > 0.0003,
                                 "viewer-muscles.png")
        assert seen["bone"] > 0.03, f"no bones on screen: {seen}"
        assert seen["violet"] > 0.002, f"no force-coloured muscle tubes: {seen}"
        assert seen["orange"] > 0.002, f"no strongly loaded (orange–yellow) tubes: {seen}"
        assert seen["green"] > 0.0003, f"no force arrow R: {seen}"
        # The green is the arrow and the ivory the bones: hiding them takes them away.
        page.get_by_role("checkbox", name="Force arrow R").click()
        no_arrow = _wait_for_colours(page, lambda c: c["green"] < 0.2 * seen["green"],
                                     "viewer-muscles-no-arrow.png")
        assert no_arrow["green"] < 0.2 * seen["green"], (seen, no_arrow)
        for bone in ("Pelvis", "Femur"):
            box = page.get_by_role("checkbox", name=bone, exact=True)
            box.click()
            expect(box).not_to_be_checked()
        no_bones = _wait_for_colours(page, lambda c: c["bone"] < 0.2 * seen["bone"],
                                     "viewer-muscles-no-bones.png")
        assert no_bones["bone"] < 0.2 * seen["bone"], (seen, no_bones)
        assert no_bones["violet"] > 0.002  # the tubes stay
        assert not errors, errors


def _wait_for_colours(page: Any, done: Any, name: str) -> dict[str, float]:
    """Screenshots until ``done(colours)`` (or a minute has passed); the last is kept."""
    shot, seen = b"", {}
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        shot = page.screenshot()
        seen = muscle_view_colours(shot)
        if done(seen):
            break
        page.wait_for_timeout(500)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    (ARTIFACTS / name).write_bytes(shot)
    return seen
