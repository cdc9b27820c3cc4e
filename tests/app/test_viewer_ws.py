"""The viewer relay over real HTTP/websockets: uvicorn, form login, viser's protocol."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import websockets

from app.viewer.scene import CAP_COLOUR, ZERO_COLOUR, srgb_to_linear
from tests.app.viewer_support import (
    VISER_SUBPROTOCOL,
    LiveApp,
    camera_message,
    cookie_header,
    glb_colours,
    live_app,
    login,
    messages_from,
    run_async,
)
from tests.conftest import HIP_A

pytest.importorskip("msgpack")
pytest.importorskip("zstandard")

EXPECTED_NODES = {
    ("GlbMessage", "/hip/sphere"),
    ("ArrowMessage", "/hip/force"),
    ("IcosphereMessage", "/hip/pole"),
    ("LabelMessage", "/hip/pole_label"),
    ("LineSegmentsMessage", "/hip/rim"),
    ("ArrowMessage", "/axes/superior"),
}
EXPECTED_CONTROLS = {"Show", "Mesh resolution", "Colour scale", "Labels", "Force arrow R",
                     "Axes", "Save image (PNG)"}


@pytest.fixture(scope="module")
def live(live_server: Any) -> LiveApp:
    """The session's ``hipstress serve`` (SQLite and PostgreSQL) with viewer records."""
    return live_app(live_server)


async def _collect(url: str, headers: dict[str, str], *, until: set[tuple[str, str]],
                   seconds: float = 20.0,
                   controls: set[str] = EXPECTED_CONTROLS) -> list[dict[str, Any]]:
    """Connect as viser's client does, send the camera, gather messages until the
    expected nodes and controls are there (then one more quiet second)."""
    messages: list[dict[str, Any]] = []
    async with websockets.connect(
        url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
        additional_headers=headers, max_size=64 * 1024 * 1024,
    ) as ws:
        assert ws.subprotocol == VISER_SUBPROTOCOL
        await ws.send(camera_message())
        async for batch in messages_from(ws, seconds):
            messages.extend(batch)
            seen = {(m["type"], m.get("name")) for m in messages}
            if until <= seen and _gui_labels(messages) >= controls:
                break
        async for batch in messages_from(ws, 1.0):  # the legend/status updates follow
            messages.extend(batch)
    return messages


def _gui_labels(messages: list[dict[str, Any]]) -> set[str]:
    return {m["props"]["label"] for m in messages
            if m["type"].startswith("Gui") and isinstance(m.get("props"), dict)
            and isinstance(m["props"].get("label"), str)}


def test_clinician_receives_the_stress_scene(live: LiveApp) -> None:
    http = login(live.base_url, "clin")
    page = http.get(f"/viewer/analyses/{live.analysis_id}")
    assert page.status_code == 200 and "<title>HIPSTRESS 3D viewer</title>" in page.text

    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}"
    messages = run_async(_collect(url, {"Cookie": cookie_header(http)},
                                    until=EXPECTED_NODES))
    seen = {(m["type"], m.get("name")) for m in messages}
    assert EXPECTED_NODES <= seen
    assert EXPECTED_CONTROLS <= _gui_labels(messages)

    # The sphere carries per-vertex colours: the colour map's top (viridis yellow) at
    # the pole, grey where there is no contact.
    glb_msg = next(m for m in messages if m["type"] == "GlbMessage")
    glb = glb_msg["props"]["glb_data"]
    glb = glb["bytes"] if isinstance(glb, dict) else glb
    doc, colours = glb_colours(bytes(glb))
    assert "NORMAL" in doc["meshes"][0]["primitives"][0]["attributes"]
    unique = {tuple(int(v) for v in c) for c in colours}
    # glTF vertex colours are linear RGB
    top = tuple(int(v) for v in srgb_to_linear(np.array([[253, 231, 37, 255]]))[0])
    grey = tuple(int(v) for v in srgb_to_linear(np.array([ZERO_COLOUR]))[0])
    assert top in unique  # viridis(1.0)
    assert grey in unique  # no contact stress
    assert len(unique) > 100  # a graded map, not a single colour

    label = next(m for m in messages if m.get("name") == "/hip/pole_label")
    # hip A with its necrosis: the viewer opens on the necrotic head (the patient's state)
    assert "pₘₐₓ = 5.34 MPa" in label["props"]["text"]
    # The legend names the unit.
    html = [m["props"].get("content", "") for m in messages
            if m["type"] == "GuiHtmlMessage"]
    updates = [json.dumps(m.get("updates", {}), ensure_ascii=False) for m in messages
               if m["type"] == "GuiUpdateMessage"]
    assert any("[MPa]" in h for h in html + updates)


@pytest.mark.parametrize("suffix", ["", "/muscles"])
@pytest.mark.parametrize("who", ["researcher", "anonymous", "cross-site"])
def test_refused_connections_get_nothing(live: LiveApp, who: str, suffix: str) -> None:
    headers: dict[str, str] = {}
    if who == "researcher":  # may not see patients' analyses
        headers["Cookie"] = cookie_header(login(live.base_url, "res"))
    if who == "cross-site":  # a logged-in browser on another site's page
        headers["Cookie"] = cookie_header(login(live.base_url, "clin"))
        headers["Origin"] = "http://evil.example"
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}{suffix}"

    async def attempt() -> None:
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
            additional_headers=headers,
        ) as ws:
            await ws.send(camera_message())
            await ws.recv()

    with pytest.raises(websockets.InvalidStatus) as info:
        run_async(attempt())
    assert info.value.response.status_code == 403


MUSCLE_CONTROLS = {"Muscle model", "Criterion", "Labels", "Force arrow R", "Pelvis",
                   "Pelvis opacity", "Femur", "Femur opacity"}


def _muscle_nodes(n: int) -> set[tuple[str, str]]:
    """Bones, muscle tubes, head sphere and R arrow of an n-muscle scene."""
    return {("MeshMessage", f"/muscles/m{i:02d}") for i in range(n)} | {
        ("MeshMessage", "/muscles/pelvis"), ("MeshMessage", "/muscles/femur"),
        ("ArrowMessage", "/muscles/R"), ("IcosphereMessage", "/muscles/head")}


def test_muscle_scene_arrives_for_the_clinician(live: LiveApp) -> None:
    from app.viewer.musculoskeletal import BONE_COLOUR

    http = login(live.base_url, "clin")
    page = http.get(f"/viewer/analyses/{live.analysis_id}/muscles")
    assert page.status_code == 200
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}/muscles"
    expected = _muscle_nodes(9)
    messages = run_async(_collect(url, {"Cookie": cookie_header(http)}, until=expected,
                                    controls=MUSCLE_CONTROLS))
    seen = {(m["type"], m.get("name")) for m in messages}
    assert expected <= seen
    assert MUSCLE_CONTROLS <= _gui_labels(messages)
    # no stress-map nodes in this scene
    assert not any(m.get("name") == "/hip/sphere" for m in messages)
    meshes = {m["name"]: m["props"] for m in messages if m["type"] == "MeshMessage"}
    # the bones: the shipped polygons (gait2392: 442 and 456 vertices), ivory, translucent
    for name, n_vertices, opacity in (("pelvis", 442, 0.55), ("femur", 456, 0.85)):
        bone = meshes[f"/muscles/{name}"]
        assert len(bone["vertices"]["bytes"]) == n_vertices * 3 * 4  # float32 xyz
        assert tuple(bone["color"]) == BONE_COLOUR
        assert bone["opacity"] == pytest.approx(opacity)
    # the tubes: closed cylinders (12 sides) whose radius differs with the PCSA
    radii = set()
    for i in range(9):
        tube = meshes[f"/muscles/m{i:02d}"]
        v = np.frombuffer(tube["vertices"]["bytes"], dtype=np.float32).reshape(-1, 3)
        assert v.shape == (26, 3)
        radii.add(round(float(np.linalg.norm(v[0] - v[-2])), 3))
    assert len(radii) > 3  # width ∝ PCSA differs between muscles
    colours = {tuple(meshes[f"/muscles/m{i:02d}"]["color"]) for i in range(9)}
    assert len(colours) > 2 and BONE_COLOUR not in colours  # coloured by force
    html = [m["props"].get("content", "") for m in messages if m["type"] == "GuiHtmlMessage"]
    updates = [json.dumps(m.get("updates", {}), ensure_ascii=False) for m in messages
               if m["type"] == "GuiUpdateMessage"]
    assert any("CC BY 3.0" in h and "Delp" in h for h in html + updates)


def test_bone_controls_change_visibility_and_opacity(live: LiveApp) -> None:
    import msgpack

    http = login(live.base_url, "clin")
    assert http.get(f"/viewer/analyses/{live.analysis_id}/muscles").status_code == 200
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}/muscles"

    async def session() -> tuple[dict[str, Any], dict[str, bool]]:
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
            additional_headers={"Cookie": cookie_header(http)}, max_size=64 * 1024 * 1024,
        ) as ws:
            await ws.send(camera_message())
            uuids: dict[str, str] = {}
            nodes: set[str] = set()
            async for batch in messages_from(ws, 20.0):
                for m in batch:
                    props = m.get("props") if isinstance(m.get("props"), dict) else {}
                    if m["type"].startswith("Gui") and "label" in props:
                        uuids[props["label"]] = m["uuid"]
                    nodes.add(str(m.get("name")))
                if {"Pelvis opacity", "Femur"} <= set(uuids) and "/muscles/femur" in nodes:
                    break
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage",
                                         "uuid": uuids["Pelvis opacity"],
                                         "updates": {"value": 0.3}}))
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage", "uuid": uuids["Femur"],
                                         "updates": {"value": False}}))
            changed: dict[str, Any] = {}
            visible: dict[str, bool] = {}
            async for batch in messages_from(ws, 10.0):
                for m in batch:
                    if m["type"] == "SceneNodeUpdateMessage":
                        changed.setdefault(m["name"], {}).update(m["updates"])
                    if m["type"] == "SetSceneNodeVisibilityMessage":
                        visible[m["name"]] = m["visible"]
                if "opacity" in changed.get("/muscles/pelvis", {}) and "/muscles/head" in visible:
                    break
            return changed, visible

    changed, visible = run_async(session())
    assert changed["/muscles/pelvis"]["opacity"] == pytest.approx(0.3)
    # hiding the femur hides it and the model's head sphere, nothing else
    assert visible == {"/muscles/femur": False, "/muscles/head": False}


def test_muscle_scene_opens_on_the_criterion_of_the_muscle_page(live: LiveApp) -> None:
    http = login(live.base_url, "clin")
    page = http.get(f"/viewer/analyses/{live.analysis_id}/muscles",
                    params={"model": "27", "criterion": "F1"})
    assert page.status_code == 200
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}/muscles"
    expected = _muscle_nodes(27)
    messages = run_async(_collect(url, {"Cookie": cookie_header(http)}, until=expected,
                                    controls={"Muscle model", "Criterion"}))
    assert expected <= {(m["type"], m.get("name")) for m in messages}
    values = {m["props"]["label"]: m.get("value") for m in messages
              if m["type"] == "GuiDropdownMessage"}
    assert values["Muscle model"] == "27" and values["Criterion"] == "F1"


def test_superseded_analysis_says_so_in_the_viewer(live: LiveApp) -> None:
    http = login(live.base_url, "clin")
    body = {k: v for k, v in HIP_A.items() if k != "necrosis"}
    old = http.post("/api/v1/analyses", json=body).json()
    new = http.post("/api/v1/analyses", json={**body, "ce_deg": 30.0,
                                              "previous_id": old["id"]}).json()
    url = f"{live.ws_url}/viewer/analyses/{old['id']}"
    messages = run_async(_collect(url, {"Cookie": cookie_header(http)},
                                  until={("LabelMessage", "/hip/pole_label")},
                                  controls={"Mesh resolution"}))
    texts = [m["props"].get("_markdown", "") for m in messages
             if m["type"] == "GuiMarkdownMessage"]
    assert any(f"SUPERSEDED by analysis {new['id']}" in t for t in texts), texts


def test_saved_image_carries_legend_and_record() -> None:
    from PIL import Image

    from app.viewer.snapshot import annotate_snapshot

    view = Image.new("RGB", (640, 400), (200, 210, 220))
    out = annotate_snapshot(view, ["HIPSTRESS · analysis #7 · patient P-1",
                                   "2026-12-16 10:00 UTC · left hip"], 0.0, 5.0, "MPa")
    assert out.width == 640 and out.height > 400
    band = np.asarray(out, dtype=int)[400:]
    assert (band < 60).all(axis=2).sum() > 300  # the caption and tick labels
    ramp = band[(band[:, :, 2] > 120) & (band[:, :, 0] < 90)]  # viridis blues/purples
    assert len(ramp) > 200
    assert (np.asarray(out, dtype=int)[:400] == (200, 210, 220)).all()  # the view intact


def test_page_needs_login_and_access(live: LiveApp) -> None:
    import httpx

    anon = httpx.get(f"{live.base_url}/viewer/analyses/{live.analysis_id}",
                     follow_redirects=False)
    assert anon.status_code in (302, 303) and "/login" in anon.headers["location"]
    res = login(live.base_url, "res")
    assert res.get(f"/viewer/analyses/{live.analysis_id}").status_code == 404
    assert res.get(f"/viewer/analyses/{live.analysis_id}/muscles").status_code == 404
    assert res.get(f"/viewer/analyses/{live.own_analysis_id}").status_code == 200
    assert res.get("/viewer/analyses/999999").status_code == 404


def test_wrong_viser_version_is_told_why(live: LiveApp) -> None:
    http = login(live.base_url, "clin")
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}"

    async def attempt() -> websockets.ConnectionClosed:
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol("viser-v0.0.1")],
            additional_headers={"Cookie": cookie_header(http)},
        ) as ws:
            try:
                await ws.recv()
            except websockets.ConnectionClosed as exc:
                return exc
        raise AssertionError("connection was not closed")

    closed = run_async(attempt())
    assert closed.rcvd is not None and closed.rcvd.code == 1002
    assert "Version mismatch" in closed.rcvd.reason


def test_share_requests_are_not_forwarded() -> None:
    import msgpack

    from app.api.routes.viewer import _blocked

    assert _blocked(msgpack.packb({"type": "ShareUrlRequest"}))
    assert _blocked(b"\xc1 not msgpack")
    assert not _blocked(camera_message())


def test_service_gives_nothing_without_a_ticket(tmp_path: Path) -> None:
    """A local process talking to the private server directly gets no scene."""
    from app.viewer.service import ViewerService

    service = ViewerService()
    service.start()
    try:
        url = f"ws://127.0.0.1:{service.port}/hipstress/forged-ticket"
        messages = run_async(_collect(url, {}, until=EXPECTED_NODES, seconds=3.0))
        names = {m.get("name") for m in messages}
        assert "/hip/sphere" not in names and "/hip/pole" not in names
        assert service.active_views() == 0
    finally:
        service.stop()


def test_controls_switch_to_necrosis_and_change_the_mesh(live: LiveApp) -> None:
    """The client's GUI updates rebuild this browser's scene: it opens on the necrotic
    head (the patient's state), switches to the intact head, changes resolution."""
    import msgpack

    http = login(live.base_url, "clin")
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}"
    cap = tuple(int(v) for v in srgb_to_linear(np.array([CAP_COLOUR]))[0])

    async def next_glb(ws: Any, seconds: float = 20.0) -> bytes:
        async for batch in messages_from(ws, seconds):
            for m in batch:
                if m["type"] == "GlbMessage" and m.get("name") == "/hip/sphere":
                    glb = m["props"]["glb_data"]
                    return bytes(glb["bytes"] if isinstance(glb, dict) else glb)
        raise AssertionError("no new sphere mesh")

    async def session() -> tuple[np.ndarray, np.ndarray, int]:
        async with websockets.connect(
            url, subprotocols=[websockets.Subprotocol(VISER_SUBPROTOCOL)],
            additional_headers={"Cookie": cookie_header(http)},
            max_size=64 * 1024 * 1024,
        ) as ws:
            await ws.send(camera_message())
            uuids: dict[str, str] = {}
            first = b""
            async for batch in messages_from(ws, 20.0):
                for m in batch:
                    props = m.get("props") if isinstance(m.get("props"), dict) else {}
                    if m["type"].startswith("Gui") and "label" in props:
                        uuids[props["label"]] = m["uuid"]
                    if m["type"] == "GlbMessage":
                        glb = m["props"]["glb_data"]
                        first = bytes(glb["bytes"] if isinstance(glb, dict) else glb)
                if first and {"Show", "Mesh resolution", "Force arrow R"} <= set(uuids):
                    break
            assert first and {"Show", "Mesh resolution", "Force arrow R"} <= set(uuids)
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage", "uuid": uuids["Show"],
                                         "updates": {"value": "intact"}}))
            intact = await next_glb(ws)
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage",
                                         "uuid": uuids["Mesh resolution"],
                                         "updates": {"value": 24}}))
            coarse = await next_glb(ws)
            # Hiding the force arrow hides it and its label, nothing else.
            await ws.send(msgpack.packb({"type": "GuiUpdateMessage",
                                         "uuid": uuids["Force arrow R"],
                                         "updates": {"value": False}}))
            hidden: dict[str, bool] = {}
            async for batch in messages_from(ws, 10.0):
                hidden.update({m["name"]: m["visible"] for m in batch
                               if m["type"] == "SetSceneNodeVisibilityMessage"})
                if "/hip/force" in hidden:
                    break
            assert hidden.get("/hip/force") is False
            assert hidden.get("/hip/force_label", False) is False
            assert all(v for k, v in hidden.items()
                       if not k.startswith("/hip/force") and k != "/hip/acetabulum")
            _, c0 = glb_colours(first)
            _, c1 = glb_colours(intact)
            _, c2 = glb_colours(coarse)
            return c1, c0, len(c2)

    intact, necrotic, coarse_vertices = run_async(session())
    assert not (intact == cap).all(axis=1).any()
    assert (necrotic == cap).all(axis=1).sum() > 50
    assert len(necrotic) == len(intact) == 2 * 49 * 192
    assert coarse_vertices == 2 * 25 * 96


def test_static_scene_file_for_playback(live: LiveApp) -> None:
    import msgpack
    import zstandard

    http = login(live.base_url, "clin")
    r = http.get(f"/viewer/analyses/{live.analysis_id}/scene.viser")
    assert r.status_code == 200
    assert int(r.headers["content-length"]) == len(r.content)  # the player needs it
    data = r.content
    inner_size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    n = int.from_bytes(inner[:8], "little")
    doc = msgpack.unpackb(inner[8:8 + n], raw=False)
    assert doc["viserVersion"] == VISER_SUBPROTOCOL[len("viser-v"):]
    names = {(m["type"], m.get("name")) for _, m in doc["messages"]}
    assert {("GlbMessage", "/hip/sphere"), ("ArrowMessage", "/hip/force"),
            ("IcosphereMessage", "/hip/pole"), ("LabelMessage", "/hip/pole_label"),
            ("LabelMessage", "/legend")} <= names
    assert any(m["type"] == "SetCameraPositionMessage" for _, m in doc["messages"])

    page = http.get(f"/viewer/analyses/{live.analysis_id}/static")
    assert page.status_code == 303
    assert page.headers["location"].endswith(
        f"?playbackPath=/viewer/analyses/{live.analysis_id}/scene.viser")
    crafted = http.get(f"/viewer/analyses/{live.analysis_id}/static",
                       params={"playbackPath": "https://elsewhere.example/x.viser"})
    assert crafted.status_code == 303
    res = login(live.base_url, "res")
    assert res.get(f"/viewer/analyses/{live.analysis_id}/scene.viser").status_code == 404


def test_lifespan_starts_and_stops_the_viewer_service(tmp_path: Path) -> None:
    import httpx

    from app.core.config import Settings
    from app.main import create_app
    from app.viewer.service import ViewerService

    settings = Settings(database_url=f"sqlite:///{tmp_path / 'v.db'}", data_dir=tmp_path,
                        secret_key="s" * 40, environment="test")
    app = create_app(settings)

    async def during_lifespan() -> tuple[Any, bool, int]:
        async with app.router.lifespan_context(app):
            service = app.state.viewer
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
                r = await c.get("/viewer/analyses/1", follow_redirects=False)
            return service, service.running, r.status_code

    service, running, status = run_async(during_lifespan())
    assert isinstance(service, ViewerService) and running
    assert status == 303  # a page of the app: login first
    assert not service.running


def test_same_origin_behind_a_proxy_is_accepted(live: LiveApp) -> None:
    """A reverse proxy that rewrites Host still passes the public name on."""
    http = login(live.base_url, "clin")
    url = f"{live.ws_url}/viewer/analyses/{live.analysis_id}"
    headers = {"Cookie": cookie_header(http), "Origin": "https://hip.example",
               "X-Forwarded-Host": "hip.example"}
    messages = run_async(_collect(url, headers, until={("GlbMessage", "/hip/sphere")},
                                  controls=set()))
    assert any(m.get("name") == "/hip/sphere" for m in messages)


def test_each_connection_gets_the_analysis_it_asked_for(live: LiveApp) -> None:
    """Two browsers at once, two analyses: each scene matches its own stored result."""
    import asyncio

    http = login(live.base_url, "clin")
    headers = {"Cookie": cookie_header(http)}
    until = {("LabelMessage", "/hip/pole_label"), ("GlbMessage", "/hip/sphere")}
    ids = (live.analysis_id, live.other_analysis_id)

    async def both() -> list[list[dict[str, Any]]]:
        return list(await asyncio.gather(*(
            _collect(f"{live.ws_url}/viewer/analyses/{i}", headers, until=until,
                     controls={"Mesh resolution"}) for i in ids)))

    scenes = run_async(both())
    for analysis_id, messages in zip(ids, scenes, strict=True):
        stored = http.get(f"/api/v1/analyses/{analysis_id}").json()["results"]
        label = next(m for m in messages if m.get("name") == "/hip/pole_label")
        shown = (stored["necrosis_stress"] or {}).get("pmax_mpa") or stored["stress"]["pmax_mpa"]
        assert f"pₘₐₓ = {shown:.2f} MPa" in label["props"]["text"]
        title = [m["props"].get("_markdown", "") for m in messages
                 if m["type"] == "GuiMarkdownMessage"]
        updates = [json.dumps(m.get("updates", {})) for m in messages
                   if m["type"] == "GuiUpdateMessage"]
        assert any(f"Analysis {analysis_id}" in t for t in title + updates)
    labels = [next(m for m in s if m.get("name") == "/hip/pole_label")["props"]["text"]
              for s in scenes]
    assert labels[0] != labels[1]
