"""The animated activity in the 3D viewer: the page keeps the computed series for its
author, the relay refuses everybody else, the scene follows the sample slider (R and the
map of sample k), an invalid sample shows the reason and no map, Play steps through the
cycle and its thread ends with the connection. Over real HTTP/websockets (uvicorn)."""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets

from tests.app.viewer_support import (
    VISER_SUBPROTOCOL,
    camera_message,
    cookie_header,
    glb_colours,
    login,
    messages_from,
    run_async,
)
from tests.conftest import csrf_from

pytest.importorskip("msgpack")
pytest.importorskip("zstandard")

#: Sample 3 is not a number, sample 5 points upwards (the load leaves the acetabulum):
#: both outside the model's validity; the others are a walking-like load.
CSV = """t,Fx,Fy,Fz
0,-20,5,-100
10,-35,12,-180
20,-45,-10,-240
30,x,-8,-200
40,-30,20,-150
50,10,0,120
60,-25,-15,-210
70,-15,8,-60
"""
INVALID_NAN, INVALID_UP = 3, 5


def _forces() -> np.ndarray:
    rows = [r.split(",") for r in CSV.strip().splitlines()[1:]]
    return np.array([[float(v) if v != "x" else math.nan for v in r[1:]] for r in rows])


def keep_activity_page(base_url: str, user: str = "clin") -> tuple[Any, str, str]:
    """Log in, compute the CSV on the activity page; the client, the page, the token."""
    http = login(base_url, user)
    form = http.get("/research/activity")
    r = http.post("/research/activity", data={"csrf_token": csrf_from(form.text), "text": CSV})
    assert r.status_code == 200, r.text[:500]
    m = re.search(r'href="/viewer/activities/([A-Za-z0-9_-]{32})"', r.text)
    assert m, "no 'Animate in 3D' link"
    return http, r.text, m.group(1)


def _world(F: np.ndarray) -> np.ndarray:
    """The pelvic frame (x medial, y anterior, z superior) in the viewer's world frame
    (X lateral, Y anterior, Z superior)."""
    return np.array([-F[0], F[1], F[2]])


def _array(prop: Any, shape: tuple[int, ...]) -> np.ndarray:
    raw = prop["bytes"] if isinstance(prop, dict) else prop
    dtype = prop.get("dtype", "<f4") if isinstance(prop, dict) else "<f4"
    return np.frombuffer(bytes(raw), dtype=dtype).reshape(shape)


def _labelled(messages: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {m["props"]["label"]: m for m in messages
            if m["type"].startswith("Gui") and isinstance(m.get("props"), dict)
            and isinstance(m["props"].get("label"), str)}


def _markdown(messages: list[dict[str, Any]]) -> list[str]:
    texts = [m["props"].get("_markdown", "") for m in messages
             if m["type"] == "GuiMarkdownMessage"]
    texts += [str(m.get("updates", {}).get("_markdown", "")) for m in messages
              if m["type"] == "GuiUpdateMessage"]
    return texts


async def _scene_session(url: str, headers: dict[str, str], steps: list[tuple[str, Any]],
                         ) -> list[list[dict[str, Any]]]:
    """Connect, wait for the scene; then for each (label, value) send the GUI update and
    gather what follows (until the R arrow or the message of that step arrived)."""
    import msgpack

    batches: list[list[dict[str, Any]]] = []
    async with websockets.connect(
        url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
        additional_headers=headers, max_size=64 * 1024 * 1024,
    ) as ws:
        await ws.send(camera_message())
        first: list[dict[str, Any]] = []
        async for batch in messages_from(ws, 30.0):
            first.extend(batch)
            names = {m.get("name") for m in first}
            if {"Sample", "Play", "Orientation"} <= set(_labelled(first)) and \
                    {"/activity/sphere", "/activity/R"} <= names:
                break
        async for batch in messages_from(ws, 1.0):  # the panel's texts follow the scene
            first.extend(batch)
        batches.append(first)
        uuids = {label: m["uuid"] for label, m in _labelled(first).items()}
        for label, value in steps:
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage", "uuid": uuids[label],
                                         "updates": {"value": value}}))
            got: list[dict[str, Any]] = []
            async for batch in messages_from(ws, 20.0):
                got.extend(batch)
                if any(m.get("name") in ("/activity/R", "/activity/message") for m in got) \
                        and any("sample " in t for t in _markdown(got)):
                    break
            async for batch in messages_from(ws, 0.5):
                got.extend(batch)
            batches.append(got)
    return batches


def test_activity_scene_follows_the_slider(live_server: Any) -> None:
    http, page, token = keep_activity_page(live_server.url)
    assert 'id="activity-viewer-frame"' in page  # the page embeds the animation
    viewer = http.get(f"/viewer/activities/{token}")
    assert viewer.status_code == 200 and "HIPSTRESS 3D viewer" in viewer.text
    url = live_server.url.replace("http://", "ws://") + f"/viewer/activities/{token}"
    k = 6
    first, moved = run_async(_scene_session(url, {"Cookie": cookie_header(http)},
                                            [("Sample", k)]))
    names = {(m["type"], m.get("name")) for m in first}
    assert {("GlbMessage", "/activity/sphere"), ("ArrowMessage", "/activity/R"),
            ("LineSegmentsMessage", "/activity/rim")} <= names
    controls = _labelled(first)
    assert controls["Sample"]["type"] == "GuiSliderMessage"
    assert controls["Sample"]["props"]["max"] == 7
    assert controls["Play"]["type"] == "GuiButtonMessage"
    # the legend states the fixed scale of the cycle with its unit
    legend = " ".join(str(m["props"].get("content", "")) for m in first
                      if m["type"] == "GuiHtmlMessage")
    legend += " ".join(str(m.get("updates", {})) for m in first
                       if m["type"] == "GuiUpdateMessage")
    assert "[m⁻²]" in legend and "fixed scale over the cycle" in legend

    # Sample k: its R arrow points along the measured force of sample k.
    arrow = next(m for m in moved if m.get("name") == "/activity/R"
                 and m["type"] == "ArrowMessage")
    pts = _array(arrow["props"]["points"], (1, 2, 3)).astype(float)
    direction = (pts[0, 1] - pts[0, 0]) / np.linalg.norm(pts[0, 1] - pts[0, 0])
    F = _world(_forces()[k])
    assert direction == pytest.approx(F / np.linalg.norm(F), abs=1e-5)
    # its length: 0.5 r per body weight
    assert np.linalg.norm(pts[0, 1] - pts[0, 0]) == pytest.approx(
        0.5 * np.linalg.norm(F) / 100, rel=1e-5)
    # and its map: a new graded sphere, and the numbers of sample k in the panel
    glb = next(m for m in moved if m["type"] == "GlbMessage"
               and m.get("name") == "/activity/sphere")
    raw = glb["props"]["glb_data"]
    _, colours = glb_colours(bytes(raw["bytes"] if isinstance(raw, dict) else raw))
    assert len({tuple(int(v) for v in c) for c in colours}) > 50
    text = " ".join(_markdown(moved))
    assert f"sample {k} of 0 … 7" in text and "t = 60" in text
    r_bw = np.linalg.norm(_forces()[k]) / 100
    assert f"R/W_B = {r_bw:.2f}" in text and "pₘₐₓ/W_B" in text and "Θ =" in text


def test_invalid_sample_shows_the_reason_not_a_map(live_server: Any) -> None:
    http, _page, token = keep_activity_page(live_server.url)
    url = live_server.url.replace("http://", "ws://") + f"/viewer/activities/{token}"
    _first, nan, up, valid = run_async(_scene_session(
        url, {"Cookie": cookie_header(http)},
        [("Sample", INVALID_NAN), ("Sample", INVALID_UP), ("Sample", 6)]))
    shown: dict[str, bool] = {}  # the nodes' visibility as the browser has it
    for got, reason in ((nan, "not a number"), (up, "force outside acetabulum")):
        assert not any(m["type"] == "GlbMessage" for m in got)  # no map sent
        shown.update({m["name"]: m["visible"] for m in got
                      if m["type"] == "SetSceneNodeVisibilityMessage"})
        assert shown.get("/activity/sphere") is False and shown["/activity/blank"] is True
        text = " ".join(_markdown(got))
        assert "Not valid" in text and "no stress map" in text
        label = next(m for m in got if m.get("name") == "/activity/message"
                     and m["type"] == "LabelMessage")
        assert reason in label["props"]["text"]
    # a valid sample brings the map back
    assert any(m["type"] == "GlbMessage" and m["name"] == "/activity/sphere" for m in valid)
    shown.update({m["name"]: m["visible"] for m in valid
                  if m["type"] == "SetSceneNodeVisibilityMessage"})
    assert shown["/activity/sphere"] is True and shown["/activity/blank"] is False
    # without a force there is no arrow; an upward force is drawn (it is the reason)
    nan_shown = {m["name"]: m["visible"] for m in nan
                 if m["type"] == "SetSceneNodeVisibilityMessage"}
    assert nan_shown["/activity/R"] is False
    up_arrow = next(m for m in up if m.get("name") == "/activity/R"
                    and m["type"] == "ArrowMessage")
    pts = _array(up_arrow["props"]["points"], (1, 2, 3)).astype(float)
    d = pts[0, 1] - pts[0, 0]
    assert d / np.linalg.norm(d) == pytest.approx(
        _world(_forces()[INVALID_UP]) / np.linalg.norm(_forces()[INVALID_UP]), abs=1e-5)


def test_another_user_gets_404_and_no_scene(live_server: Any) -> None:
    import httpx

    _http, _page, token = keep_activity_page(live_server.url, "clin")
    other = login(live_server.url, "res")
    assert other.get(f"/viewer/activities/{token}").status_code == 404
    assert other.get(f"/viewer/activities/{'A' * 32}").status_code == 404  # unknown
    # malformed tokens are refused before any file is looked up, never a 500
    for bad in ("..%2F..%2Fsecret_key", "A" * 31, "A" * 33, "%00" * 11, "A" * 5000,
                f"{token[:-1]}%2Fx"):
        r = other.get(f"/viewer/activities/{bad}")
        assert 400 <= r.status_code < 500, (bad, r.status_code)
    anon = httpx.get(f"{live_server.url}/viewer/activities/{token}", follow_redirects=False)
    assert anon.status_code in (302, 303) and "/login" in anon.headers["location"]
    url = live_server.url.replace("http://", "ws://") + f"/viewer/activities/{token}"

    async def attempt() -> None:
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
            additional_headers={"Cookie": cookie_header(other)},
        ) as ws:
            await ws.send(camera_message())
            await ws.recv()

    with pytest.raises(websockets.InvalidStatus) as info:
        run_async(attempt())
    assert info.value.response.status_code == 403


def test_kept_activity_is_its_authors_only(tmp_path: Path) -> None:
    from app.services.activity import parse_csv
    from app.services.activity_store import KEEP_PER_USER, keep_activity, kept_activity
    from app.services.errors import NotFound

    t, F, tcol = parse_csv(CSV)
    args = dict(name="walk.csv", t=t, F_pbw=F, time_column=tcol, beta_normal_deg=49.4,
                beta_dysplastic_deg=10.0, gamma_deg=70.3, r_mm=27.0)
    token = keep_activity(tmp_path, user_id=1, **args)
    kept = kept_activity(tmp_path, token, 1)
    assert np.array_equal(np.isnan(kept.F_pbw), np.isnan(F))
    assert np.allclose(kept.F_pbw[~np.isnan(F)], F[~np.isnan(F)])
    for bad in ((token, 2), ("../" + token[3:], 1), ("A" * 32, 1)):
        with pytest.raises(NotFound):
            kept_activity(tmp_path, *bad)
    # bounded: the oldest of one user's activities go first
    tokens = [keep_activity(tmp_path, user_id=1, **args) for _ in range(KEEP_PER_USER)]
    with pytest.raises(NotFound):
        kept_activity(tmp_path, token, 1)
    assert kept_activity(tmp_path, tokens[-1], 1).name == "walk.csv"


def test_play_steps_through_the_cycle_and_stops_with_the_client(tmp_path: Path) -> None:
    """In-process service: Play advances the slider; the thread ends on disconnect."""
    import asyncio

    import msgpack

    from app.services.activity import parse_csv
    from app.services.activity_store import keep_activity, kept_activity
    from app.viewer.service import SceneRequest, ViewerService

    t, F, tcol = parse_csv(CSV)
    token = keep_activity(tmp_path, user_id=1, name="walk.csv", t=t, F_pbw=F,
                          time_column=tcol, beta_normal_deg=49.4, beta_dysplastic_deg=10.0,
                          gamma_deg=70.3, r_mm=27.0)
    request = SceneRequest(analysis_id=0, inputs={}, results={}, kind="activity",
                           activity=kept_activity(tmp_path, token, 1))
    service = ViewerService()
    service.start()
    try:
        url = service.upstream_url(service.issue_ticket(request))

        async def session() -> tuple[set[int], Any]:
            async with websockets.connect(
                url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
                max_size=64 * 1024 * 1024,
            ) as ws:
                await ws.send(camera_message())
                first: list[dict[str, Any]] = []
                async for batch in messages_from(ws, 30.0):
                    first.extend(batch)
                    if {"Play", "Sample"} <= set(_labelled(first)):
                        break
                controls = _labelled(first)
                slider = controls["Sample"]["uuid"]
                await ws.send(msgpack.packb({"type": "GuiUpdateMessage",
                                             "uuid": controls["Play"]["uuid"],
                                             "updates": {"value": True}}))
                values: set[int] = set()
                async for batch in messages_from(ws, 30.0):
                    values |= {int(m["updates"]["value"]) for m in batch
                               if m["type"] == "GuiUpdateMessage" and m["uuid"] == slider
                               and "value" in m.get("updates", {})}
                    if values == set(range(8)):  # every sample (it wraps at the end)
                        break
                view = next(iter(service._views.values()))
                assert view.playing
            return values, view

        values, view = run_async(session())
        assert values == set(range(8))
        for _ in range(100):  # the disconnect reaches viser shortly after the close
            if not view.playing and service.active_views() == 0:
                break
            asyncio.run(asyncio.sleep(0.1))
        assert not view.playing and service.active_views() == 0
    finally:
        service.stop()


def test_activity_page_recomputes_the_right_series(live_server: Any) -> None:
    """A new file wins over the previous series (hidden field), which keeps its name;
    the example button gives the example. Each computation gets its own animation."""
    http = login(live_server.url, "clin")
    csrf = csrf_from(http.get("/research/activity").text)
    first = http.post("/research/activity", data={"csrf_token": csrf},
                      files={"file": ("walk.csv", CSV.encode(), "text/csv")})
    assert first.status_code == 200 and first.text.count("<tr data-index=") == 8
    assert "walk.csv: 8 samples" in first.text
    again = http.post("/research/activity", data={"csrf_token": csrf, "text": CSV,
                                                  "source": "walk.csv", "at": "2"})
    assert "walk.csv: 8 samples" in again.text
    two = "t,Fx,Fy,Fz\n0,-20,5,-100\n1,-30,5,-200\n"
    new = http.post("/research/activity", data={"csrf_token": csrf, "text": CSV,
                                                "source": "walk.csv"},
                    files={"file": ("two.csv", two.encode(), "text/csv")})
    assert "two.csv: 2 samples" in new.text and new.text.count("<tr data-index=") == 2
    example = http.post("/research/activity", data={"csrf_token": csrf, "text": CSV,
                                                    "example": "1"})
    assert "synthetic example: 101 samples" in example.text
    tokens = {re.search(r"/viewer/activities/([A-Za-z0-9_-]{32})", r.text).group(1)  # type: ignore[union-attr]
              for r in (first, again, new, example)}
    assert len(tokens) == 4


@pytest.mark.parametrize("orientation", ["normal", "dysplastic"])
def test_frames_carry_the_series_numbers(orientation: str) -> None:
    """Per sample, the sphere's largest stress is the series' p_max/W_B (so the pole is
    where the model puts it), triangles face outwards, the scale is the cycle's."""
    from app.services.activity import parse_csv, synthetic_csv
    from app.viewer.activity import ActivitySeries
    from app.viewer.scene import colour_lut
    from hipmodel.activity import activity_stress
    from hipmodel.stress import stress_field

    t, F, tcol = parse_csv(synthetic_csv())
    res = activity_stress(t, F)
    series = ActivitySeries(res, F, {"normal": 49.4, "dysplastic": 10.0}, 70.3, tcol)
    s = series.series(orientation)
    sphere = series.sphere(orientation)
    v = sphere.vertices.astype(float)
    tri = v[sphere.faces]
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(normals, axis=1)
    real = area > 1e-9  # the grid's pole triangles are degenerate (zero area)
    assert real.mean() > 0.9
    assert (np.einsum("ij,ij->i", normals[real], tri.mean(axis=1)[real]) > 0).all()  # outward
    top = float(np.nanmax(s.p_max))
    assert series.scale(orientation) == pytest.approx(top)
    peak = int(np.nanargmax(s.p_max))
    for k in [*range(0, series.n, 7), peak]:
        f = series.frame(orientation, k)
        assert f.valid and f.pole is not None
        # the stress the colours were made of, recomputed at the world vertices
        world_axis = sphere.axis * np.array([-1.0, 1.0, 1.0])
        p = stress_field(v, f.pole, float(s.p0[k]), world_axis)
        assert p.max() == pytest.approx(float(s.p_max[k]), rel=2e-3)
        # the cycle's peak sample reaches the top colour, samples well below it do not
        yellow = bool((f.colours == colour_lut()[-1]).all(axis=1).any())
        if k == peak:
            assert yellow
        elif float(s.p_max[k]) < 0.99 * top:
            assert not yellow
