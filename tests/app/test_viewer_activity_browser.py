"""The activity animation in Debian's chromium (SwiftShader WebGL): from the activity
page's "Animate in 3D" the viewer draws the coloured sphere and the orange R arrow, and
Play moves through the cycle.

Skipped when chromium is missing, unless HIPSTRESS_REQUIRE_BROWSER is set (then it fails),
through the conftest's ``chromium_browser``.
"""

from __future__ import annotations

import io
import re
import time
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from tests.app.test_viewer_browser import ARGS, ARTIFACTS, viridis_fraction
from tests.app.viewer_support import PASSWORD
from tests.conftest import CHROMIUM

pytestmark = [pytest.mark.browser,
              pytest.mark.parametrize("backend", ["sqlite"], scope="session")]


@pytest.fixture(scope="module")
def browser(chromium_browser: Any) -> Iterator[Any]:
    b = chromium_browser.browser_type.launch(executable_path=CHROMIUM, args=ARGS)
    try:
        yield b
    finally:
        b.close()


def orange_fraction(png: bytes) -> float:
    """Fraction of strongly saturated orange pixels: the R arrow (240, 120, 20). The
    viridis map never takes a hue below ~50°, the red pole marker sits near 0°."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float) / 255.0
    mx, mn = rgb.max(-1), rgb.min(-1)
    sat = np.where(mx > 0, (mx - mn) / np.maximum(mx, 1e-9), 0.0)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    hue = (((g - b) / np.maximum(mx - mn, 1e-9)) % 6) * 60.0
    orange = (mx == r) & (hue >= 15) & (hue <= 42) & (sat > 0.7) & (mx > 0.35)
    return float(orange.sum() / orange.size)


def test_activity_animation_draws_sphere_and_arrow(live_server: Any, browser: Any) -> None:
    context = browser.new_context(viewport={"width": 1100, "height": 800})
    try:
        page = context.new_page()
        errors: list[str] = []
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto(f"{live_server.url}/login")
        page.fill("input[name=username]", "clin")
        page.fill("input[name=password]", PASSWORD)
        page.click("button[type=submit], input[type=submit]")
        page.wait_for_load_state()
        page.goto(f"{live_server.url}/research/activity")
        page.get_by_role("button", name="Use the synthetic example").click()
        page.wait_for_load_state()
        link = page.locator("a#activity-animate")
        href = link.get_attribute("href") or ""
        assert re.fullmatch(r"/viewer/activities/[A-Za-z0-9_-]{32}", href), href
        assert page.locator("iframe#activity-viewer-frame").count() == 1

        page.goto(f"{live_server.url}{href}")
        page.wait_for_selector("canvas", timeout=60_000)
        page.get_by_text("Sample", exact=True).first.wait_for(timeout=60_000)
        shot, seen, orange = b"", (0.0, 0.0, 0.0), 0.0
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            shot = page.screenshot()
            seen, orange = viridis_fraction(shot), orange_fraction(shot)
            if seen[1] > 0.003 and seen[2] > 0.003 and orange > 0.0005:
                break
            page.wait_for_timeout(500)
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        (ARTIFACTS / "viewer-activity.png").write_bytes(shot)
        assert seen[0] > 0.02, f"no coloured sphere on screen: {seen}"
        assert seen[1] > 0.003 and seen[2] > 0.003, f"not a graded map: {seen}"
        assert orange > 0.0005, f"no R arrow on screen: {orange}"

        # Play steps through the cycle: the panel's sample number changes; Pause stops.
        panel = page.get_by_text(re.compile(r"sample \d+ of 0 … 100")).first
        before = panel.inner_text()
        page.get_by_role("button", name="Play").click()
        page.wait_for_function(
            "t => !document.body.innerText.includes(t)", arg=before.split("·")[0].strip(),
            timeout=30_000)
        page.get_by_role("button", name="Pause").click()
        page.get_by_role("button", name="Play").wait_for(timeout=10_000)
        assert not errors, errors
    finally:
        context.close()
