"""The first stress sphere (issue 14 part 4) over real HTTP/websockets: the relay has
the sphere sent before the browser's viewer is ready, the sent colours are the stress
field's, and the result page's static picture of it."""

from __future__ import annotations

import io
import math
from typing import Any

import httpx
import numpy as np
import pytest
import websockets

from app.schemas.inputs import HipInputs
from app.services.compute import compute
from app.viewer.scene import ZERO_COLOUR, colour_lut, srgb_to_linear
from hipmodel.geometry import acetabular_frame
from hipmodel.stress import stress_field
from tests.app.viewer_support import (
    HIP_A,
    VISER_SUBPROTOCOL,
    LiveApp,
    camera_message,
    cookie_header,
    glb_colours,
    glb_positions,
    live_app,
    login,
    messages_from,
    run_async,
)

pytest.importorskip("msgpack")
pytest.importorskip("zstandard")


@pytest.fixture(scope="module")
def live(live_server: Any) -> LiveApp:
    return live_app(live_server)


def _labels(messages: list[dict[str, Any]]) -> set[str]:
    return {m["props"]["label"] for m in messages
            if m["type"].startswith("Gui") and isinstance(m.get("props"), dict)
            and isinstance(m["props"].get("label"), str)}


def _early_session(live: LiveApp, analysis_id: int) -> tuple[list[dict[str, Any]],
                                                              list[dict[str, Any]]]:
    """Messages before the client sends any camera message (until the sphere), and
    after it sends one (until the controls and the rim are there)."""
    http = login(live.base_url, "clin")
    url = f"{live.ws_url}/viewer/analyses/{analysis_id}"

    async def run() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        before: list[dict[str, Any]] = []
        after: list[dict[str, Any]] = []
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
            additional_headers={"Cookie": cookie_header(http)}, max_size=64 * 1024 * 1024,
        ) as ws:
            async for batch in messages_from(ws, 20.0):
                before.extend(batch)
                if any(m.get("name") == "/hip/sphere" for m in before):
                    break
            async for batch in messages_from(ws, 1.0):  # nothing else comes unasked
                before.extend(batch)
            await ws.send(camera_message())
            async for batch in messages_from(ws, 20.0):
                after.extend(batch)
                if ("Mesh resolution" in _labels(after)
                        and any(m.get("name") == "/hip/rim" for m in after)):
                    break
            async for batch in messages_from(ws, 1.0):
                after.extend(batch)
        return before, after

    result: tuple[list[dict[str, Any]], list[dict[str, Any]]] = run_async(run())
    return result


def _glb(message: dict[str, Any]) -> bytes:
    glb = message["props"]["glb_data"]
    return bytes(glb["bytes"] if isinstance(glb, dict) else glb)


def test_the_sphere_comes_alone_before_the_browser_is_ready(live: LiveApp) -> None:
    before, after = _early_session(live, live.analysis_id)
    spheres = [m for m in before if m["type"] == "GlbMessage"]
    assert [m["name"] for m in spheres] == ["/hip/sphere"]
    # only the sphere (and the lights) so far: no controls, labels or arrows
    assert not _labels(before)
    assert not {m.get("name") for m in before} & {"/hip/rim", "/hip/force", "/hip/pole_label"}
    # once the browser's camera is there: the controls and the rest of the scene, and
    # the sphere is not sent a second time
    assert {"Show", "Mesh resolution", "Colour scale", "Save image (PNG)"} <= _labels(after)
    names = {m.get("name") for m in after}
    assert {"/hip/rim", "/hip/force", "/hip/pole_label", "/axes/superior"} <= names
    assert not [m for m in after if m["type"] == "GlbMessage"]


def test_the_sent_sphere_carries_the_stress_field(live: LiveApp) -> None:
    """The colours of the mesh the browser gets first (hip of ϑCE 24°, no necrosis, side
    not recorded) are the colour map of hipmodel's stress field at each vertex, within
    one step of the 256-colour map — at the peak (the top of the scale) too."""
    before, _ = _early_session(live, live.other_analysis_id)
    glb = _glb(next(m for m in before if m.get("name") == "/hip/sphere"))
    _, colours = glb_colours(glb)
    world = glb_positions(glb).astype(float)
    model = -world[:, ::-1]  # the viewer's world frame (X lateral, Y anterior, Z up)

    inputs = {k: v for k, v in HIP_A.items() if k != "necrosis"} | {"ce_deg": 24.0}
    results = compute(HipInputs(**inputs))
    stress = results["stress"]
    axis = np.asarray(acetabular_frame(math.radians(24.0)))[2]
    pole = np.asarray(stress["pole_vector"], dtype=float)
    lut = srgb_to_linear(colour_lut())[:, :3].astype(int)  # glTF colours are linear
    grey = srgb_to_linear(np.array([ZERO_COLOUR]))[0, :3].astype(int)
    # The rim ring of vertices is there twice, once for each side (float32 puts both
    # copies on the rim): evaluate rim vertices just inside the loaded hemisphere and
    # leave out their unloaded (grey) copies.
    on_rim = np.abs(model @ axis) < 1e-5
    unloaded_copy = on_rim & (colours[:, :3].astype(int) == grey).all(axis=1)
    points = np.where(on_rim[:, None], model + 1e-5 * axis, model)
    p = stress_field(points, pole / np.linalg.norm(pole), float(stress["p0_bw"]), axis)
    p[unloaded_copy] = 0.0
    t = p / float(stress["pmax_bw"])  # the automatic scale 0 … p_max

    loaded = np.nonzero(p > 0)[0]
    assert len(loaded) > 1000
    # this hip's stress pole lies beyond the acetabular rim: p_max is on the rim, where
    # the vertex nearest the pole carries the top of the scale
    assert not stress["pole_in_weight_bearing_area"]
    peak = int(np.argmax(p))
    assert on_rim[peak] and t[peak] > 0.99
    assert (colours[peak, :3].astype(int) == lut[255]).all()
    for i in [peak, *loaded[:: max(1, len(loaded) // 300)]]:
        k = int(round(min(t[i], 1.0) * 255))
        near = lut[max(k - 1, 0):k + 2]
        assert (np.abs(near - colours[i, :3].astype(int)).max(axis=1) <= 1).any(), (
            i, t[i], colours[i])


def test_static_picture_of_the_sphere(live: LiveApp) -> None:
    from PIL import Image

    clin = login(live.base_url, "clin")
    r = clin.get(f"/viewer/analyses/{live.other_analysis_id}/preview.png")
    assert r.status_code == 200 and r.headers["content-type"] == "image/png"
    assert "no-store" not in r.headers["cache-control"]  # the page's preload reuses it
    img = np.asarray(Image.open(io.BytesIO(r.content)).convert("RGBA"))
    assert img.shape == (640, 640, 4)
    # the sphere in the middle, where the viewer's initial camera puts it, coloured by
    # the map; transparent around it
    middle = img[290:350, 290:350]
    assert (middle[..., 3] == 255).all()
    rgb = middle[..., :3].astype(int)
    assert ((rgb.max(-1) - rgb.min(-1)) > 60).mean() > 0.5
    assert img[10, 10, 3] == 0
    # the same access rules as the viewer
    anon = httpx.get(f"{live.base_url}/viewer/analyses/{live.analysis_id}/preview.png",
                     follow_redirects=False)
    assert anon.status_code in (302, 303)
    res = login(live.base_url, "res")
    assert res.get(f"/viewer/analyses/{live.analysis_id}/preview.png").status_code == 404
    assert res.get(f"/viewer/analyses/{live.own_analysis_id}/preview.png").status_code == 200


def test_result_page_has_the_static_picture_after_the_frame(live: LiveApp) -> None:
    page = login(live.base_url, "clin").get(f"/analyses/{live.analysis_id}")
    assert page.status_code == 200
    src = f"/viewer/analyses/{live.analysis_id}/preview.png"
    assert 'id="viewer-placeholder"' in page.text and f'<img src="{src}"' in page.text
    # the frame's page is asked for first: the viewer's start-up is the longer path
    assert page.text.index('id="viewer-frame"') < page.text.index(f'<img src="{src}"')
