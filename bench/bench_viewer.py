"""Benchmark of the 3D viewer's scene building (issue 5; target < 100 ms per scene).

Prints, for hip A of the spec (with necrosis) at several mesh resolutions:
(a) the pure scene description (mesh, stress field, colours, geometry, legend),
(b) its glTF export (what ``add_mesh_trimesh`` sends), and (c) a cached lookup through
the service's scene cache. Then (d) the time from a websocket connection to the private
viser server until the sphere mesh has arrived, (e) the ``.viser`` file export, and
(f) the same connection through the whole application (uvicorn, login cookie, access
check, ticket, relay) on a temporary SQLite database.

Run: ``.venv/bin/python bench/bench_viewer.py [--repeat 20]``
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import time

from app.schemas.inputs import HipInputs
from app.services.compute import compute
from app.viewer.scene import SceneOptions, build_stress_scene
from app.viewer.service import SUBPROTOCOL, SceneRequest, ViewerService

HIP_A = HipInputs(l_mm=199.1, c_mm=60.9, h_mm=143.1, z_mm=60.6, x_mm=17.4, r_mm=22.5,
                  ce_deg=32.0, weight_kg=70.0,
                  necrosis={"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0})


def timed(fn, repeat: int) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    """Median and best wall time [ms] of ``fn()`` over ``repeat`` calls."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times), min(times)


def _names(frame: bytes) -> list[str]:
    """Node names in one viser frame (zstd-compressed msgpack after a 16-byte header)."""
    import msgspec
    import zstandard

    raw, comp = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + comp], max_output_size=raw)
    return [m.get("name", "") for m in msgspec.msgpack.decode(inner)["messages"]]


async def first_mesh(url: str, headers: dict[str, str] | None = None) -> float:
    """Seconds from connecting until the sphere's glTF message arrives."""
    import msgspec
    import websockets

    camera = msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
        "position": [0.0, -2.0, 4.5], "fov": 0.9, "near": 0.01, "far": 1000.0,
        "image_height": 600, "image_width": 800, "look_at": [0.0, 0.0, 0.0],
        "up_direction": [0.0, 0.0, 1.0]})
    t0 = time.perf_counter()
    async with websockets.connect(url, subprotocols=[websockets.Subprotocol(SUBPROTOCOL)],
                                  additional_headers=headers or {},
                                  max_size=64 * 1024 * 1024) as ws:
        await ws.send(camera)
        while True:
            frame = await ws.recv()
            assert isinstance(frame, bytes)
            if "/hip/sphere" in _names(frame):
                return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    args = parser.parse_args()

    inputs = HIP_A.model_dump()
    results = compute(HIP_A)
    build_stress_scene(inputs, results).glb()  # imports, LUT, first export: not counted

    print(f"{'resolution':>10} {'vertices':>9} {'state':>9} {'scene ms':>10} "
          f"{'glTF ms':>9} {'total ms':>9}  (median / best of {args.repeat})")
    worst = 0.0
    for res in (24, 48, 96, 120):
        for state in ("intact", "necrosis"):
            opts = SceneOptions(resolution=res, state=state)  # type: ignore[arg-type]
            scene = build_stress_scene(inputs, results, opts)
            s_med, s_min = timed(lambda o=opts: build_stress_scene(inputs, results, o),
                                 args.repeat)
            g_med, g_min = timed(scene.glb, args.repeat)
            worst = max(worst, s_med + g_med)
            print(f"{res:>10} {len(scene.vertices):>9} {state:>9} "
                  f"{s_med:>5.1f}/{s_min:<4.1f} {g_med:>5.1f}/{g_min:<4.1f} "
                  f"{s_med + g_med:>8.1f}")
    print(f"worst median scene + glTF: {worst:.1f} ms (target < 100 ms): "
          f"{'OK' if worst < 100 else 'MISSED'}")

    service = ViewerService()
    request = SceneRequest(analysis_id=1, inputs=inputs, results=results)
    service.cache.scene(request, SceneOptions())
    c_med, _ = timed(lambda: service.cache.scene(request, SceneOptions()), args.repeat)
    print(f"cached scene lookup: {c_med * 1e3:.1f} µs")

    service.start()
    try:
        latencies = []
        for _ in range(5):
            url = service.upstream_url(service.issue_ticket(request))
            latencies.append(asyncio.run(first_mesh(url)) * 1e3)
        print(f"connect → sphere mesh received (private server, default resolution): "
              f"median {statistics.median(latencies):.0f} ms, best {min(latencies):.0f} ms")
        t0 = time.perf_counter()
        service.export_scene(request)
        first = (time.perf_counter() - t0) * 1e3
        e_med, _ = timed(lambda: service.export_scene(request), args.repeat)
        print(f".viser scene file: first {first:.0f} ms, cached {e_med * 1e3:.0f} µs, "
              f"{len(service.export_scene(request)) / 1024:.0f} KiB")
    finally:
        service.stop()

    relay_latency(inputs)


def relay_latency(inputs: dict) -> None:  # type: ignore[type-arg]
    """Connect → sphere mesh through the whole app: uvicorn, login cookie, access check,
    ticket, relay (SQLite in a temporary directory)."""
    import re
    import socket
    import tempfile
    import threading
    from pathlib import Path

    import httpx
    import uvicorn

    from app.core.config import Settings
    from app.core.db import Database
    from app.main import create_app
    from app.services.analyses import create_analysis
    from app.services.users import create_user

    tmp = Path(tempfile.mkdtemp(prefix="bench-viewer-"))
    url = f"sqlite:///{tmp / 'bench.db'}"
    db = Database(url)
    db.migrate()
    with db.session() as session:
        user, _ = create_user(session, username="bench", role="clinician",
                              password="kestrel-viewer-hips-58")
        analysis_id = create_analysis(session, HIP_A, user=user).id
        session.commit()
    db.dispose()
    app = create_app(Settings(database_url=url, data_dir=tmp, secret_key="b" * 40,
                              environment="test"))
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    while not server.started:
        time.sleep(0.05)
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}") as http:
            token = re.search(r'name="csrf_token" value="([^"]+)"', http.get("/login").text)
            assert token is not None
            http.post("/login", data={"username": "bench", "password": "kestrel-viewer-hips-58",
                                      "csrf_token": token.group(1), "next": "/"})
            cookie = "; ".join(f"{c.name}={c.value}" for c in http.cookies.jar)
        ws_url = f"ws://127.0.0.1:{port}/viewer/analyses/{analysis_id}"
        latencies = [asyncio.run(first_mesh(ws_url, {"Cookie": cookie})) * 1e3
                     for _ in range(5)]
        print(f"connect → sphere mesh through the app's relay (login, access check, "
              f"ticket): median {statistics.median(latencies):.0f} ms, "
              f"best {min(latencies):.0f} ms, first {latencies[0]:.0f} ms")
    finally:
        server.should_exit = True
        thread.join(timeout=15)


if __name__ == "__main__":
    main()
