"""First stress sphere in the browser (issue 14, part 4): phases from opening the result
page to a drawn sphere, b8c441f (before this work) and this working tree side by side in
one run.

Two application servers run at once on fresh SQLite databases (``_sphere_server.py``):
one from a ``git archive`` copy of a git revision (default b8c441f, the previous
implementation) and one from this tree. Headless Debian chromium (Playwright, WebGL in
software through SwiftShader) opens the result page ``/analyses/{id}`` of hip A (with
necrosis), old and new alternately, and an init script in every frame records, as
milliseconds after the navigation start of the result page:

(a) ``static map``: the placeholder stress map on the result page is decoded and shown
    (the new page only; the old page shows nothing in the viewer's place until the 3D
    view draws);
(b) ``ws created``: the viewer client creates its websocket; ``first frame``: its first
    message from the server arrives (the connection is open);
(c) ``mesh``: the websocket message that carries the sphere (``/hip/sphere``) arrives;
(d) ``draw call``: the page issues the WebGL draw call of the sphere (the only mesh of
    over 100,000 indices); ``sphere``: the sphere is on the canvas — every 30 ms a
    probe reads the middle of the WebGL drawing buffer (kept with
    ``preserveDrawingBuffer``, for both servers alike) and waits until most of those
    pixels are strongly coloured (the colour map or the red necrotic cap, not the
    white/grey background). The probe runs on the page's main thread, so it can see
    the picture only once that thread is free again: work that follows the first
    frame (new: the controls and the rest of the scene arrive after the sphere) may
    delay the probe more than the picture;
(e) ``3D shown``: the new page has swapped its placeholder for the 3D view.

Every page view uses an analysis not shown before (the server's scene cache is cold,
as for a new result). "first visit" is a fresh browser profile (nothing cached);
"repeat visit" opens a second analysis in the same profile (the browser may reuse what
it cached). It also prints the bytes of the websocket frames up to the mesh.

SwiftShader renders WebGL on the CPU: drawing the first frame, compiling shaders and
parsing the viewer's bundle are slower than in a browser with a GPU, and the two
shared cores of this machine also run the servers. The per-phase differences show what
is software rendering: (c)→(d) is mostly the WebGL work.

Run: ``.venv/bin/python bench/bench_sphere.py [--rounds 5] [--base b8c441f]``
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import httpx

ROOT = Path(__file__).resolve().parents[1]
SERVER = Path(__file__).resolve().with_name("_sphere_server.py")
CHROMIUM = "/usr/bin/chromium"
ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
VIEWPORT: Any = {"width": 1280, "height": 3200}  # the viewer is in view without scrolling

# Runs in every frame before the page's scripts: timestamps are epoch milliseconds
# (timeOrigin + now), comparable between the result page and its iframe.
PROBE = r"""(() => {
  const now = () => performance.timeOrigin + performance.now();
  const rec = window.__hsBench = {drawn: null, drawCall: null, placeholder: null,
                                  swapped: null};
  let gl = null;
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (type, attrs) {
    if (type !== 'webgl' && type !== 'webgl2') return getContext.call(this, type, attrs);
    const c = getContext.call(this, type,
                              Object.assign({}, attrs || {}, {preserveDrawingBuffer: true}));
    if (c && (!gl || this.width * this.height >= gl.canvas.width * gl.canvas.height)) gl = c;
    if (c && !c.__hsWrapped) {
      // the sphere's draw call: the only mesh with over 100,000 indices (48 rings)
      const draw = c.drawElements;
      c.drawElements = function (mode, count, type, offset) {
        if (rec.drawCall === null && count > 100000) rec.drawCall = now();
        return draw.call(this, mode, count, type, offset);
      };
      c.__hsWrapped = true;
    }
    return c;
  };
  const coloured = () => {
    if (!gl || gl.isContextLost()) return false;
    const w = gl.drawingBufferWidth, h = gl.drawingBufferHeight;
    if (w < 50 || h < 50) return false;
    const s = Math.max(8, Math.round(0.15 * h));
    const d = new Uint8Array(s * s * 4);
    const bound = gl.getParameter(gl.FRAMEBUFFER_BINDING);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.readPixels(Math.round((w - s) / 2), Math.round((h - s) / 2), s, s, gl.RGBA,
                  gl.UNSIGNED_BYTE, d);
    gl.bindFramebuffer(gl.FRAMEBUFFER, bound);
    let n = 0, total = 0;
    for (let i = 0; i < d.length; i += 4 * 5) {
      const mx = Math.max(d[i], d[i + 1], d[i + 2]), mn = Math.min(d[i], d[i + 1], d[i + 2]);
      if (mx > 50 && (mx - mn) / mx > 0.35) n++;
      total++;
    }
    return n > 0.5 * total;
  };
  const tick = () => {
    const img = document.querySelector('#viewer-placeholder img');  // the new page
    if (rec.placeholder === null && img && img.complete && img.naturalWidth > 0)
      rec.placeholder = now();
    const holder = document.querySelector('#viewer-embed');
    if (rec.swapped === null && holder && holder.classList.contains('viewer-ready'))
      rec.swapped = now();
    if (rec.drawn === null && coloured()) rec.drawn = now();
    setTimeout(tick, 30);
  };
  setTimeout(tick, 30);
})();"""

COLLECT = """() => ({drawn: window.__hsBench.drawn, drawCall: window.__hsBench.drawCall,
  placeholder: window.__hsBench.placeholder,
  swapped: window.__hsBench.swapped, origin: performance.timeOrigin})"""

PHASES = (("static map", "placeholder"), ("ws created", "ws"), ("first frame", "first_frame"),
          ("mesh", "mesh"), ("draw call", "draw_call"),
          ("sphere", "drawn"), ("3D shown", "swapped"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _messages(frame: bytes) -> list[dict[str, Any]]:
    """Messages of one viser frame (zstd-compressed msgpack after a 16-byte header)."""
    import msgspec
    import zstandard

    raw, comp = int.from_bytes(frame[:8], "little"), int.from_bytes(frame[8:16], "little")
    inner = zstandard.ZstdDecompressor().decompress(frame[16:16 + comp], max_output_size=raw)
    return list(msgspec.msgpack.decode(inner)["messages"])


class Server:
    """One ``_sphere_server.py`` process serving the ``app`` of ``tree``."""

    def __init__(self, name: str, tree: Path, tmp: Path) -> None:
        self.name = name
        self.port = _free_port()
        data = tmp / f"data-{name}"
        data.mkdir()
        env = {k: v for k, v in os.environ.items() if not k.startswith("HIPSTRESS_")}
        env["PYTHONPATH"] = str(tree)
        self.log = open(data / "server.log", "wb")  # noqa: SIM115 - closed in stop()
        self.process = subprocess.Popen(
            [sys.executable, str(SERVER), str(data), str(self.port)], cwd=tree, env=env,
            stdout=subprocess.PIPE, stderr=self.log)
        assert self.process.stdout is not None
        line = self.process.stdout.readline()
        if not line:
            raise SystemExit(f"{name} server failed: see {data / 'server.log'}")
        self.analyses: list[int] = json.loads(line)["analyses"]
        self.url = f"http://127.0.0.1:{self.port}"
        for _ in range(300):
            try:
                if httpx.get(self.url + "/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        else:
            raise SystemExit(f"{name} server did not become ready")

    def next_analysis(self) -> int:
        return self.analyses.pop(0)

    def stop(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=20)
        self.log.close()


def _login(page: Any, url: str) -> None:
    sys.path.insert(0, str(SERVER.parent))
    from _sphere_server import PASSWORD, USER

    page.goto(f"{url}/login")
    page.fill("input[name=username]", USER)
    page.fill("input[name=password]", PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_load_state()
    if "/login" in page.url:
        raise SystemExit("login failed")


def _view(page: Any, server: Server, timeout_s: float = 90.0) -> dict[str, float | None]:
    """Open one result page and return the phase times [ms after navigation start]."""
    aid = server.next_analysis()
    # The viser client runs its websocket in a worker, which init scripts do not reach:
    # Playwright reports it (creation and every frame); stamps are taken as the events
    # arrive (a few ms late at most, alike for both servers).
    events: list[tuple[str, float, bytes]] = []

    def on_ws(ws: Any) -> None:
        events.append(("created", time.time() * 1e3, b""))
        ws.on("framereceived", lambda payload: events.append(
            ("frame", time.time() * 1e3, payload if isinstance(payload, bytes) else b"")))

    page.on("websocket", on_ws)
    page.goto(f"{server.url}/analyses/{aid}", wait_until="commit")
    deadline = time.monotonic() + timeout_s
    frame = None
    while time.monotonic() < deadline:
        frame = next((f for f in page.frames if f"/viewer/analyses/{aid}" in f.url), None)
        if frame is not None:
            try:
                if frame.evaluate("window.__hsBench && window.__hsBench.drawn") is not None:
                    break
            except Exception:  # noqa: BLE001 - the frame is still navigating
                pass
        page.wait_for_timeout(20)
    else:
        raise SystemExit(f"{server.name}: no sphere drawn within {timeout_s:.0f} s")
    page.wait_for_timeout(300)  # let the new page swap its placeholder
    page.remove_listener("websocket", on_ws)
    top = page.evaluate(COLLECT)
    inner = frame.evaluate(COLLECT)
    t0 = top["origin"]
    out: dict[str, float | None] = {"placeholder": None, "swapped": None}
    for key in ("placeholder", "swapped"):
        if top[key] is not None:
            out[key] = top[key] - t0
    out["drawn"] = inner["drawn"] - t0
    out["draw_call"] = inner["drawCall"] - t0 if inner["drawCall"] else None
    out["ws"] = next((t - t0 for kind, t, _ in events if kind == "created"), None)
    out["first_frame"] = next((t - t0 for kind, t, _ in events if kind == "frame"), None)
    out["mesh"] = None
    total = 0
    for kind, t, data in events:
        if kind != "frame" or len(data) < 16:
            continue
        total += len(data)
        if any(m.get("name") == "/hip/sphere" for m in _messages(data)):
            out["mesh"] = t - t0
            out["bytes_to_mesh"] = total
            out["mesh_frame_bytes"] = len(data)
            out["mesh_frame_raw"] = int.from_bytes(data[:8], "little")
            break
    return out


def _median(values: Sequence[float | None]) -> float | None:
    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else None


def _fmt(v: float | None, unit: str = "ms") -> str:
    return "—" if v is None else f"{v:,.0f} {unit}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--base", default="b8c441f",
                        help="git revision of the old side (main before issue 14's viewer work)")
    args = parser.parse_args()

    from playwright.sync_api import sync_playwright

    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"{os.getloadavg()[2]:.2f} (1/5/15 min), {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="bench-sphere-") as tmp_name:
        tmp = Path(tmp_name)
        old_tree = tmp / "old"
        old_tree.mkdir()
        archive = subprocess.run(["git", "archive", args.base], cwd=ROOT, check=True,
                                 capture_output=True).stdout
        (tmp / "old.tar").write_bytes(archive)
        with tarfile.open(tmp / "old.tar") as tar:
            tar.extractall(old_tree, filter="data")
        servers = {"old": Server("old", old_tree, tmp), "new": Server("new", ROOT, tmp)}
        results: dict[tuple[str, str], list[dict[str, float | None]]] = {}
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=ARGS)
                for r in range(args.rounds):
                    order = ("old", "new") if r % 2 == 0 else ("new", "old")
                    for name in order:
                        context = browser.new_context(viewport=VIEWPORT)
                        page = context.new_page()
                        _login(page, servers[name].url)
                        page.add_init_script(PROBE)
                        for visit in ("first visit", "repeat visit"):
                            results.setdefault((name, visit), []).append(
                                _view(page, servers[name]))
                        context.close()
                browser.close()
        finally:
            for s in servers.values():
                s.stop()

    print(f"median of {args.rounds} page views each, ms after navigation start of the "
          f"result page (old = {args.base}, new = this tree); ratio = old / new")
    for visit in ("first visit", "repeat visit"):
        old, new = results[("old", visit)], results[("new", visit)]
        print(f"\n{visit}:\n  {'phase':<14} {'old':>10} {'new':>10} {'ratio':>7}")

        def row(label: str, o: float | None, n: float | None, unit: str = "ms",
                scale: float = 1.0, note: str = "") -> None:
            ratio = f"{o / n:6.2f}×" if o and n else "     —"
            print(f"  {label:<14} {_fmt(o and o / scale, unit):>10} "
                  f"{_fmt(n and n / scale, unit):>10} {ratio:>7}{note}")

        for label, key in PHASES:
            row(label, _median([v.get(key) for v in old]), _median([v.get(key) for v in new]))
        first_new = [min(x for x in (v.get("placeholder"), v["drawn"]) if x is not None)
                     for v in new]
        row("first picture", _median([v["drawn"] for v in old]), _median(first_new),
            note="  (old: the sphere; new: the static map)")

        def span(rows: list[dict[str, float | None]], a: str, b: str) -> float | None:
            return _median([r[b] - r[a] for r in rows  # type: ignore[operator]
                            if r.get(a) is not None and r.get(b) is not None])

        row("ws → sphere", span(old, "first_frame", "drawn"), span(new, "first_frame", "drawn"),
            note="  (client start-up, WebGL in software, the scene's messages)")
        for label, key in (("bytes to mesh", "bytes_to_mesh"),
                           ("mesh frame", "mesh_frame_bytes"),
                           ("mesh raw", "mesh_frame_raw")):
            row(label, _median([v.get(key) for v in old]), _median([v.get(key) for v in new]),
                unit="KiB", scale=1024)
    mesh_error()


def mesh_error() -> None:
    """Colour error of coarser sphere meshes (the trade-off of sending fewer vertices).

    The colours of the mesh, interpolated between its vertices, against a 120-ring
    mesh (nearly the exact field), at 300,000 random points on the sphere: the median
    and 99th percentile of the largest sRGB channel difference [0–255] (one step of the
    256-colour map is about 1) and the share of the sphere's area that differs by more
    than 3 (the bands along the contact border and the necrotic cap's border).
    """
    import numpy as np

    sys.path.insert(0, str(ROOT))
    sys.path.insert(0, str(SERVER.parent))
    from _sphere_server import HIP_A

    from app.schemas.inputs import HipInputs
    from app.services.compute import compute
    from app.viewer.preview import _mesh_colours
    from app.viewer.scene import SceneOptions, build_stress_scene

    hip = HipInputs(**HIP_A)  # type: ignore[arg-type]
    inputs, results = hip.model_dump(), compute(hip)
    p = np.random.default_rng(1).normal(size=(300_000, 3))
    p /= np.linalg.norm(p, axis=1)[:, None]
    print("\nmesh resolution vs colour error (hip A; the viewer's default is 48 rings):")
    print(f"  {'state':<9} {'rings':>5} {'vertices':>8} {'median':>7} {'p99':>6} "
          f"{'area >3':>8}")
    states: tuple[Literal["intact", "necrosis"], ...] = ("intact", "necrosis")
    for state in states:
        ref = _mesh_colours(build_stress_scene(
            inputs, results, SceneOptions(resolution=120, state=state)), p)
        for n in (24, 32, 36, 48, 64):
            s = build_stress_scene(inputs, results,
                                   SceneOptions(resolution=n, state=state))
            d = np.abs(_mesh_colours(s, p) - ref).max(axis=1)
            print(f"  {state:<9} {n:>5} {len(s.vertices):>8} {np.median(d):>7.2f} "
                  f"{np.percentile(d, 99):>6.1f} {100 * (d > 3).mean():>7.2f}%")


if __name__ == "__main__":
    main()
