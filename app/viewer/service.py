"""Serving stress scenes with viser, privately, one scene per browser connection.

One :class:`viser.ViserServer` runs on 127.0.0.1 (an OS-chosen port) in its own thread.
It is never exposed: browsers reach it only through the websocket relay of
:mod:`app.api.routes.viewer`, which checks the login and the right to see the analysis
first. The relay then asks :meth:`ViewerService.issue_ticket` for a one-time ticket bound
to that analysis and opens its upstream connection on ``/hipstress/<ticket>``. When
viser reports the new client, the service reads the ticket back from the connection's
request path, consumes it and builds that client's own scene and controls
(``client.scene`` / ``client.gui``), so two browsers never share an analysis and a
connection without a valid ticket gets an empty scene.

Scene descriptions (mesh, colours, geometry, and the glTF bytes of the coloured sphere)
are cached per (analysis id, :class:`~app.viewer.scene.SceneOptions`); stored analyses
are immutable, so the id identifies the content.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import math
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any, Generic, TypeVar

import numpy as np

from app.viewer.musculoskeletal import BONE_COLOUR, R_COLOUR, MuscleScene, build_muscle_scene
from app.viewer.scene import (
    CAMERA_FOV,
    CAMERA_LOOK_AT,
    CAMERA_POSITION,
    CAMERA_UP,
    RESOLUTIONS,
    SceneOptions,
    State,
    StressScene,
    build_stress_scene,
    has_necrosis,
    stress_unit,
)

__all__ = [
    "SUBPROTOCOL",
    "SceneRequest",
    "Visibility",
    "ViewerService",
    "draw_stress_scene",
    "service_for",
    "viewer_service",
]

log = logging.getLogger(__name__)

#: Websocket subprotocol of the bundled viser client (the version is pinned).
SUBPROTOCOL = "viser-v1.1.1"
_TICKET_PATH = "/hipstress/"

#: Lighting of every scene: viser's default directional lights and an ambient light, no
#: environment map (its reflections wash the colour map out towards white).
AMBIENT_INTENSITY = 1.0

# Labels of the GUI controls (the tests look for them).
_STATE_LABELS = {"intact": "intact", "necrosis": "with necrosis"}


@dataclasses.dataclass(frozen=True)
class SceneRequest:
    """What one authorised browser connection may see.

    Attributes
    ----------
    analysis_id : int
        Id of the stored analysis (cache key).
    inputs, results : mapping
        The stored inputs and results of that analysis.
    title : str
        Heading of the control panel (no patient data).
    kind : {"stress", "muscles", "activity"}
        The stress map of the articular sphere, the muscle-model scene, or the animated
        activity (:mod:`app.viewer.activity`; then ``activity`` is the kept activity and
        ``analysis_id`` is 0).
    side : {"left", "right"} or None
        The patient's hip: a left hip's stress scene is mirrored (part of the cache key).
    caption : tuple of str
        What a saved image carries under the picture: the record (patient identifier for
        users who may see patients, else the analysis id), the date, the side and, for a
        corrected analysis, that it is superseded.
    model, criterion : str
        The muscle model and criterion the muscle scene opens on (chosen on the muscle
        page).
    activity : KeptActivity or None
        The activity of an "activity" scene (:mod:`app.services.activity_store`).
    """

    analysis_id: int
    inputs: Mapping[str, Any]
    results: Mapping[str, Any]
    title: str = ""
    kind: str = "stress"  # or "muscles"
    side: str | None = None
    caption: tuple[str, ...] = ()
    model: str = "9"
    criterion: str = "F3"
    activity: Any = None


@dataclasses.dataclass(frozen=True, eq=False)
class _Built:
    scene: StressScene
    glb: bytes
    build_s: float


K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class _LRU(Generic[K, V]):
    """Thread-safe least-recently-used cache; values are built outside the lock."""

    def __init__(self, size: int) -> None:
        self._size = size
        self._items: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: K, build: Callable[[], V]) -> V:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                self.hits += 1
                return self._items[key]
        value = build()  # concurrent misses of one key build twice; both are equal
        with self._lock:
            self.misses += 1
            self._items[key] = value
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return value

    def clear(self) -> None:
        with self._lock:
            self._items.clear()


class _SceneCache(_LRU[tuple[int, str | None, SceneOptions], _Built]):
    """Built stress scenes (description and glTF) by (analysis id, side, options)."""

    def scene(self, request: SceneRequest, options: SceneOptions) -> _Built:
        def build() -> _Built:
            t0 = time.perf_counter()
            scene = build_stress_scene(request.inputs, request.results, options,
                                       side=request.side)
            return _Built(scene, scene.glb(), time.perf_counter() - t0)

        return self.get((request.analysis_id, request.side, options), build)


class _MuscleCache(_LRU[tuple[int, str | None, str, str], MuscleScene]):
    """Muscle scenes (one optimisation each) by (analysis id, side, model, criterion)."""

    def scene(self, request: SceneRequest, model: str, criterion: str) -> MuscleScene:
        return self.get(
            (request.analysis_id, request.side, model, criterion),
            lambda: build_muscle_scene(request.inputs, model=model, criterion=criterion,
                                       side=request.side))


class ViewerService:
    """The private viser server, its tickets and the scene cache.

    Parameters
    ----------
    host : str, optional
        Interface of the private server; keep it on loopback.
    ticket_ttl_s : float, optional
        Lifetime of an unused ticket [s]. A ticket is redeemed when the browser's first
        camera message reaches viser, right after the relay connects.
    cache_size : int, optional
        Number of built scenes kept.
    """

    def __init__(
        self, *, host: str = "127.0.0.1", ticket_ttl_s: float = 120.0, cache_size: int = 64
    ) -> None:
        self.host = host
        self.ticket_ttl_s = ticket_ttl_s
        self.cache = _SceneCache(cache_size)
        self.muscle_cache = _MuscleCache(cache_size)
        self._server: Any = None
        self._tickets: dict[str, tuple[float, SceneRequest]] = {}
        self._lock = threading.Lock()
        self._views: dict[int, Any] = {}  # client id → its view
        self._export_server: Any = None
        self._export_lock = threading.Lock()
        self._exports: _LRU[tuple[int, str | None, SceneOptions], bytes] = _LRU(16)

    # -- life cycle -------------------------------------------------------------------
    @property
    def running(self) -> bool:
        """Whether the private viser server is up."""
        return self._server is not None

    def start(self) -> None:
        """Start the private viser server (idempotent, thread-safe)."""
        with self._lock:
            if self._server is not None:
                return
            import viser

            if f"viser-v{viser.__version__}" != SUBPROTOCOL:
                raise RuntimeError(
                    f"viser {viser.__version__} is installed but the relay speaks "
                    f"{SUBPROTOCOL}; install the pinned version"
                )
            server = _new_private_server(self.host)
            server.on_client_connect(self._on_connect)
            server.on_client_disconnect(self._on_disconnect)
            self._server = server
            log.info("viewer server started", extra={"port": server.get_port()})

    def stop(self) -> None:
        """Stop the private servers and forget tickets, views and cached scenes."""
        with self._lock:
            server, self._server = self._server, None
            self._tickets.clear()
            views = list(self._views.values())
            self._views.clear()
        for view in views:
            close = getattr(view, "close", None)
            if close is not None:
                close()
        with self._export_lock:
            export, self._export_server = self._export_server, None
            self._exports.clear()
        for s in (server, export):
            if s is not None:
                with contextlib.redirect_stdout(io.StringIO()):
                    s.stop()
        self.cache.clear()
        self.muscle_cache.clear()

    @property
    def port(self) -> int:
        """Port of the private server (starts it if needed)."""
        self.start()
        return int(self._server.get_port())

    # -- static scene files -------------------------------------------------------------
    def export_scene(self, request: SceneRequest, options: SceneOptions | None = None) -> bytes:
        """The stress scene as a ``.viser`` file for viser's client (``?playbackPath=``).

        Drawn on a second private viser server that no browser is given a ticket for:
        scene serialisation records that server's shared scene, so live clients never
        see it. The file has the scene, the lighting and the initial view, not the GUI
        (viser does not record GUI elements); a legend label replaces the colour bar.
        """
        options = options or SceneOptions()
        return self._exports.get((request.analysis_id, request.side, options),
                                 lambda: self._serialise(request, options))

    def _serialise(self, request: SceneRequest, options: SceneOptions) -> bytes:
        with self._export_lock:  # one scene at a time on the export server
            server = self._export_server
            if server is None:
                server = self._export_server = _new_private_server(self.host)
                server.scene.configure_environment_map(hdri=None)
            built = self.cache.scene(request, options)
            s = built.scene
            server.scene.reset()
            server.scene.add_light_ambient("/light/ambient", intensity=AMBIENT_INTENSITY)
            draw_stress_scene(server.scene, s, built.glb, Visibility())
            lo, hi = s.scale
            server.scene.add_label(
                "/legend",
                f"contact stress [{s.unit}]: viridis {lo:.3g} (purple) … {hi:.3g} (yellow);"
                " grey: no contact",
                position=(0.0, 1.6, -1.3), anchor="top-center")
            data: bytes = server.get_scene_serializer().serialize()
            server.scene.reset()
            return data

    # -- tickets ----------------------------------------------------------------------
    def issue_ticket(self, request: SceneRequest) -> str:
        """A one-time ticket that lets the next upstream connection see ``request``."""
        self.start()
        ticket = secrets.token_urlsafe(32)
        now = time.monotonic()
        with self._lock:
            for t, (issued, _) in list(self._tickets.items()):
                if now - issued > self.ticket_ttl_s:
                    del self._tickets[t]
            self._tickets[ticket] = (now, request)
        return ticket

    def revoke(self, ticket: str) -> None:
        """Forget a ticket that was not used (its relay connection has ended)."""
        with self._lock:
            self._tickets.pop(ticket, None)

    def upstream_url(self, ticket: str) -> str:
        """Websocket URL of the private server for one ticket."""
        return f"ws://{self.host}:{self.port}{_TICKET_PATH}{ticket}"

    def _redeem(self, ticket: str | None) -> SceneRequest | None:
        if not ticket:
            return None
        with self._lock:
            entry = self._tickets.pop(ticket, None)
        if entry is None or time.monotonic() - entry[0] > self.ticket_ttl_s:
            return None
        return entry[1]

    def _ticket_of(self, client: Any) -> str | None:
        # viser 1.1.1 exposes no public accessor for a client's request path; read it
        # from the websocket connection it keeps per client. Any failure (another viser
        # version) means no ticket, hence an empty scene: the safe side.
        try:
            conn = self._server._websock_server._live_connections[client.client_id]
            path = str(conn.request.path)
        except (AttributeError, KeyError, TypeError):
            return None
        if not path.startswith(_TICKET_PATH):
            return None
        return path[len(_TICKET_PATH):].split("?", 1)[0] or None

    # -- clients ----------------------------------------------------------------------
    def _on_connect(self, client: Any) -> None:
        request = self._redeem(self._ticket_of(client))
        if request is None:
            client.gui.add_markdown("No scene: open the viewer from an analysis page.")
            return
        view: Any
        if request.kind == "activity":
            from app.viewer.activity import ActivityView

            view = ActivityView(self, client, request)
        elif request.kind == "muscles":
            view = _MuscleView(self, client, request)
        else:
            view = _ClientView(self, client, request)
        with self._lock:
            self._views[client.client_id] = view
        view.setup()

    def _on_disconnect(self, client: Any) -> None:
        with self._lock:
            view = self._views.pop(client.client_id, None)
        close = getattr(view, "close", None)
        if close is not None:
            close()  # e.g. the activity's play thread

    def active_views(self) -> int:
        """Number of connected browsers with a scene."""
        with self._lock:
            return len(self._views)


def _no_share(verbose: bool = True) -> None:
    return None


def _new_private_server(host: str) -> Any:
    """A quiet viser server on ``host`` and an OS-chosen port, without sharing."""
    import viser

    # viser prints a banner with its (private) address; keep it out of our logs.
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host=host, port=0, verbose=False)
    # The share button would open a public tunnel to this private server; hide it and
    # make the request a no-op (the relay also drops the message).
    server.gui.configure_theme(show_share_button=False, show_logo=False)
    server.request_share_url = _no_share  # type: ignore[method-assign]
    # Every scene is normalised (head radius 1, centre at the origin), so one initial
    # view from above serves all; "reset view" returns to it.
    server.initial_camera.position = CAMERA_POSITION
    server.initial_camera.look_at = CAMERA_LOOK_AT
    server.initial_camera.up = CAMERA_UP
    server.initial_camera.fov = CAMERA_FOV
    return server


def _nice_ceiling(x: float) -> float:
    """Round ``x`` up to a "nice" number (1, 1.5, 2, 3, 4, 5, 6 or 8 × a power of ten)."""
    if x <= 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0):
        if m * 10**e >= x:
            return m * 10**e
    return 10.0 ** (e + 1)


@dataclasses.dataclass(frozen=True)
class Visibility:
    """Which optional parts of the stress scene are shown."""

    labels: bool = True
    force: bool = True
    axes: bool = True
    acetabulum: bool = False

    def by_node(self) -> dict[str, bool]:
        """Visibility of every optional scene node, by node name."""
        axes_labels = self.labels and self.axes
        return {
            "/hip/force": self.force,
            "/hip/acetabulum": self.acetabulum,
            "/hip/pole_label": self.labels,
            "/hip/force_label": self.labels and self.force,
            "/axes/lateral": self.axes,
            "/axes/anterior": self.axes,
            "/axes/superior": self.axes,
            "/axes/acetabular_axis": self.axes,
            "/axes/lateral_label": axes_labels,
            "/axes/anterior_label": axes_labels,
            "/axes/superior_label": axes_labels,
            "/axes/acetabular_axis_label": axes_labels,
        }


def draw_stress_scene(sc: Any, s: StressScene, glb: bytes, vis: Visibility) -> None:
    """Add (or replace) the nodes of a stress scene in a viser ``SceneApi``.

    Used for a live client's ``client.scene`` and for the private export server's
    ``server.scene`` alike, so the ``.viser`` file shows what the live viewer shows.
    """
    shown = vis.by_node()
    # The coloured sphere: the glTF that add_mesh_trimesh would send, cached.
    sc.add_glb("/hip/sphere", glb_data=glb, cast_shadow=False, receive_shadow=False)
    sc.add_line_segments("/hip/rim", s.rim, (25, 25, 25), thickness=0.018)
    if s.cap_outline is not None:
        sc.add_line_segments("/hip/cap_outline", s.cap_outline, (150, 20, 20),
                             thickness=0.012)
    sc.add_mesh_simple(
        "/hip/acetabulum", *_hemisphere(s), color=(200, 200, 210), opacity=0.25,
        side="double", cast_shadow=False, receive_shadow=False,
        visible=shown["/hip/acetabulum"])
    sc.add_icosphere("/hip/pole", radius=0.045, color=(230, 30, 30), position=s.pole,
                     subdivisions=3, cast_shadow=False, receive_shadow=False)
    # p_max where it is: a white ball at the rim or the cap border when the pole itself
    # carries no stress, and the value's label there
    sc.add_icosphere("/hip/pmax", radius=0.04, color=(250, 250, 250), position=s.peak,
                     subdivisions=3, cast_shadow=False, receive_shadow=False,
                     visible=s.peak_where != "pole")
    sc.add_label("/hip/pole_label", s.pole_label, position=s.peak * 1.12,
                 anchor="bottom-center", visible=shown["/hip/pole_label"])
    sc.add_arrows("/hip/force", s.force, (240, 120, 20), shaft_radius=0.03,
                  head_radius=0.08, head_length=0.2, visible=shown["/hip/force"])
    sc.add_label("/hip/force_label", s.force_label, position=s.force[0, 0],
                 anchor="bottom-center", visible=shown["/hip/force_label"])
    for a in s.axes:
        sc.add_arrows(f"/axes/{a.name}", a.points, a.colour, shaft_radius=0.012,
                      head_radius=0.04, head_length=0.1, visible=shown[f"/axes/{a.name}"])
        sc.add_label(f"/axes/{a.name}_label", a.label, position=a.points[0, 1],
                     anchor="center-left", visible=shown[f"/axes/{a.name}_label"])
    sc.add_line_segments("/axes/acetabular_axis", s.acetabular_axis, (90, 90, 90),
                         thickness=0.012, visible=shown["/axes/acetabular_axis"])
    sc.add_label("/axes/acetabular_axis_label", "acetabular axis",
                 position=s.acetabular_axis[0, 1], anchor="center-left",
                 visible=shown["/axes/acetabular_axis_label"])


class _ClientView:
    """Scene nodes and controls of one browser connection."""

    def __init__(self, service: ViewerService, client: Any, request: SceneRequest) -> None:
        self.service = service
        self.client = client
        self.request = request
        self.necrosis = has_necrosis(request.inputs, request.results)
        self.unit, factor = stress_unit(request.results)
        peaks = [float(request.results["stress"]["pmax_bw"]) * factor]
        if self.necrosis:
            peaks.append(float(request.results["necrosis_stress"]["pmax_bw"]) * factor)
        self.fixed_default = _nice_ceiling(max(peaks))
        self.options = SceneOptions()
        self._lock = threading.Lock()
        self.gui: dict[str, Any] = {}

    # GUI ---------------------------------------------------------------------------
    def setup(self) -> None:
        gui = self.client.gui
        gui.configure_theme(
            show_share_button=False, show_logo=False, control_width="medium",
            brand_color=(33, 102, 172),
        )
        self.client.scene.configure_environment_map(hdri=None)
        self.client.scene.add_light_ambient("/light/ambient", intensity=AMBIENT_INTENSITY)
        title = self.request.title or f"Analysis {self.request.analysis_id}"
        gui.add_markdown(f"**{title}** — contact stress on the articular sphere")
        g = self.gui
        if self.necrosis:
            # The necrotic head is the patient's state: it is what the viewer opens on.
            g["state"] = gui.add_dropdown(
                "Show", tuple(_STATE_LABELS.values()), initial_value=_STATE_LABELS["necrosis"],
                hint="with the necrotic cap unloaded (the patient's state), or the intact head")
        lo, hi = RESOLUTIONS
        g["resolution"] = gui.add_slider(
            "Mesh resolution", min=lo, max=hi, step=6, initial_value=self.options.resolution,
            hint="rings per hemisphere")
        g["scale_mode"] = gui.add_dropdown(
            "Colour scale", ("auto", "fixed"), initial_value="auto",
            hint="auto: 0 … p_max of this hip; fixed: the same range for every patient")
        step = 0.1 if self.unit == "MPa" else 100.0
        g["scale_min"] = gui.add_number(
            f"Scale min [{self.unit}]", 0.0, min=0.0, step=step, disabled=True)
        g["scale_max"] = gui.add_number(
            f"Scale max [{self.unit}]", self.fixed_default, min=step, step=step,
            disabled=True)
        g["labels"] = gui.add_checkbox("Labels", True)
        g["force"] = gui.add_checkbox("Force arrow R", True)
        g["axes"] = gui.add_checkbox("Axes", True)
        g["acetabulum"] = gui.add_checkbox("Acetabulum (translucent)", False)
        g["save"] = gui.add_button("Save image (PNG)", hint="download the current view")
        g["legend"] = gui.add_html("")
        g["status"] = gui.add_markdown("")

        for key in ("state", "resolution", "scale_mode", "scale_min", "scale_max"):
            if key in g:
                g[key].on_update(lambda _event: self.rebuild())
        for key in ("labels", "force", "axes", "acetabulum"):
            g[key].on_update(lambda _event: self._apply_visibility())
        g["save"].on_click(lambda _e: self.save_image())
        self.rebuild()

    def _options_from_gui(self) -> SceneOptions:
        g = self.gui
        state: State = "intact"
        if "state" in g and g["state"].value == _STATE_LABELS["necrosis"]:
            state = "necrosis"
        fixed = g["scale_mode"].value == "fixed"
        g["scale_min"].disabled = not fixed
        g["scale_max"].disabled = not fixed
        scale = None
        if fixed:
            lo, hi = float(g["scale_min"].value), float(g["scale_max"].value)
            if hi > lo:
                scale = (lo, hi)
        return SceneOptions(resolution=int(g["resolution"].value), state=state, scale=scale)

    # Scene -------------------------------------------------------------------------
    def rebuild(self) -> None:
        with self._lock:
            try:
                options = self._options_from_gui()
                built = self.service.cache.scene(self.request, options)
            except ValueError as exc:
                self.gui["status"].content = f"Cannot show this view: {exc}"
                return
            except Exception:  # noqa: BLE001 - a bad record must not kill the viewer
                log.exception("stress scene failed", extra={"analysis": self.request.analysis_id})
                self.gui["status"].content = "This analysis cannot be shown in 3D."
                return
            self.options = options
            self._draw(built.scene, built.glb)
            self.gui["legend"].content = built.scene.legend_html
            self.gui["status"].content = (
                f"{len(built.scene.vertices)} vertices, {len(built.scene.faces)} triangles"
            )

    def _visibility(self) -> Visibility:
        g = self.gui
        return Visibility(labels=bool(g["labels"].value), force=bool(g["force"].value),
                          axes=bool(g["axes"].value), acetabulum=bool(g["acetabulum"].value))

    def _draw(self, s: StressScene, glb: bytes) -> None:
        with self.client.atomic():
            draw_stress_scene(self.client.scene, s, glb, self._visibility())
        self.scene = s

    def _apply_visibility(self) -> None:
        sc = self.client.scene
        with self._lock, self.client.atomic():
            for name, visible in self._visibility().by_node().items():
                handle = sc.get_handle_by_name(name)
                if handle is not None:
                    handle.visible = visible

    def save_image(self) -> None:
        """Render the client's current view and send it back as a PNG download, with the
        colour legend, the record, the date and the side under the picture."""
        from PIL import Image

        from app.viewer.snapshot import annotate_snapshot

        cam = self.client.camera
        width = int(min(max(cam.image_width, 64), 2400))
        height = int(min(max(cam.image_height, 64), 2400))
        try:
            image = self.client.get_render(
                height=height, width=width, transport_format="png", timeout=30.0)
        except (TimeoutError, RuntimeError) as exc:
            self.gui["status"].content = f"Image not saved: {exc}"
            return
        picture = Image.fromarray(np.asarray(image, dtype=np.uint8)).convert("RGB")
        s = self.scene
        lines = [*self.request.caption,
                 "intact head" if self.options.state == "intact" else
                 "with the necrotic cap unloaded"]
        buf = io.BytesIO()
        annotate_snapshot(picture, lines, s.scale[0], s.scale[1], s.unit).save(buf, format="PNG")
        name = f"hipstress-analysis-{self.request.analysis_id}-{self.options.state}.png"
        self.client.send_file_download(name, buf.getvalue(), save_immediately=True)


class _MuscleView:
    """Musculoskeletal scene of one browser connection: model and criterion controls,
    per-bone visibility and opacity."""

    def __init__(self, service: ViewerService, client: Any, request: SceneRequest) -> None:
        self.service = service
        self.client = client
        self.request = request
        self._lock = threading.Lock()
        self.gui: dict[str, Any] = {}
        self.bones: dict[str, Any] = {}  # bone id → its mesh handles (the head sphere too)
        self.placed_camera = False
        self.drawn = 0

    def setup(self) -> None:
        from app.viewer.musculoskeletal import BONES
        from hipmodel.optimisation import CRITERIA, MODELS

        gui = self.client.gui
        gui.configure_theme(show_share_button=False, show_logo=False,
                            brand_color=(33, 102, 172))
        self.client.scene.configure_environment_map(hdri=None)
        self.client.scene.add_light_ambient("/light/ambient", intensity=AMBIENT_INTENSITY)
        title = self.request.title or f"Analysis {self.request.analysis_id}"
        gui.add_markdown(f"**{title}** — muscle model (static optimisation)")
        g = self.gui
        model = self.request.model if self.request.model in MODELS else "9"
        criterion = self.request.criterion if self.request.criterion in CRITERIA else "F3"
        g["model"] = gui.add_dropdown("Muscle model", tuple(MODELS), initial_value=model)
        g["criterion"] = gui.add_dropdown(
            "Criterion", tuple(CRITERIA), initial_value=criterion,
            hint="optimisation criterion (hipmodel.optimisation.CRITERIA)")
        g["labels"] = gui.add_checkbox("Labels", False)
        g["force"] = gui.add_checkbox("Force arrow R", True)
        with gui.add_folder("Bones"):
            for name, (_file, label, opacity) in BONES.items():
                g[f"{name}_show"] = gui.add_checkbox(label, True)
                g[f"{name}_opacity"] = gui.add_slider(f"{label} opacity", 0.1, 1.0, 0.05,
                                                      opacity)
                g[f"{name}_show"].on_update(lambda _e, n=name: self._apply_bone(n))
                g[f"{name}_opacity"].on_update(lambda _e, n=name: self._apply_bone(n))
        g["legend"] = gui.add_html("")
        g["status"] = gui.add_markdown("")
        g["model"].on_update(lambda _e: self.rebuild())
        g["criterion"].on_update(lambda _e: self.rebuild())
        g["labels"].on_update(lambda _e: self.rebuild())
        g["force"].on_update(lambda _e: self.rebuild())
        self.rebuild()

    def _apply_bone(self, name: str) -> None:
        # visibility and opacity change the existing nodes (no new scene)
        show = bool(self.gui[f"{name}_show"].value)
        opacity = float(self.gui[f"{name}_opacity"].value)
        for handle in self.bones.get(name, ()):
            handle.visible = show
            handle.opacity = opacity

    def rebuild(self) -> None:
        from hipmodel.validation import ModelDomainError

        g = self.gui
        with self._lock:
            try:
                scene = self.service.muscle_cache.scene(
                    self.request, str(g["model"].value), str(g["criterion"].value))
            except (KeyError, ValueError, ModelDomainError) as exc:
                g["status"].content = f"No solution: {exc}"
                return
            except Exception:  # noqa: BLE001 - a bad record must not kill the viewer
                log.exception("muscle scene failed", extra={"analysis": self.request.analysis_id})
                g["status"].content = "The muscle model cannot be shown for this analysis."
                return
            self._draw(scene)
            g["legend"].content = scene.legend_html
            g["status"].content = f"{len(scene.names)} muscles"

    def _draw(self, m: MuscleScene) -> None:
        sc = self.client.scene
        show_labels = bool(self.gui["labels"].value)
        # Node names are stable (the models' muscles are m00…m26): re-adding replaces.
        for i in range(len(m.names), self.drawn):
            sc.remove_by_name(f"/muscles/m{i:02d}")
        for i in range(self.drawn):
            if not show_labels or i >= len(m.names):
                sc.remove_by_name(f"/muscles/m{i:02d}_label")
        self.drawn = len(m.names)
        with self.client.atomic():
            if not self.bones:  # the bones depend on the pelvis only, not on the model
                for bone in m.bones:
                    show = bool(self.gui[f"{bone.name}_show"].value)
                    opacity = float(self.gui[f"{bone.name}_opacity"].value)
                    handles = [sc.add_mesh_simple(
                        f"/muscles/{bone.name}", bone.vertices, bone.faces, color=BONE_COLOUR,
                        opacity=opacity, side="double", cast_shadow=False,
                        receive_shadow=False, visible=show)]
                    if bone.name == "femur":  # the model's head sphere goes with the femur
                        handles.append(sc.add_icosphere(
                            "/muscles/head", radius=1.0, color=BONE_COLOUR, subdivisions=4,
                            opacity=opacity, cast_shadow=False, receive_shadow=False,
                            visible=show))
                    self.bones[bone.name] = handles
            for i, name in enumerate(m.names):
                vertices, faces = m.tubes[i]
                sc.add_mesh_simple(
                    f"/muscles/m{i:02d}", vertices, faces,
                    color=tuple(int(c) for c in m.colours[i]), cast_shadow=False,
                    receive_shadow=False)
                if show_labels:
                    sc.add_label(
                        f"/muscles/m{i:02d}_label",
                        f"{name}: {m.forces_bw[i]:.2f} W_B",
                        position=m.segments[i].mean(axis=0), anchor="center-left")
            sc.add_arrows("/muscles/R", m.force, R_COLOUR, shaft_radius=0.14,
                          head_radius=0.36, head_length=0.8,
                          visible=bool(self.gui["force"].value))
            sc.add_label("/muscles/R_label", f"R/W_B = {m.R_bw:.2f}",
                         position=m.force[0, 0], anchor="bottom-center",
                         visible=bool(self.gui["force"].value))
        if not self.placed_camera:
            # position first: setting it shifts look_at along (viser's CameraHandle)
            self.client.camera.position = m.camera_position
            self.client.camera.look_at = m.camera_look_at
            self.client.camera.up_direction = (0.0, 0.0, 1.0)
            self.placed_camera = True


@dataclasses.dataclass(frozen=True)
class _Hemi:
    vertices: np.ndarray
    faces: np.ndarray


_HEMI_CACHE: dict[tuple[float, ...], _Hemi] = {}


def _hemisphere(s: StressScene) -> tuple[np.ndarray, np.ndarray]:
    """Translucent acetabular shell (radius 1.04 r) about the scene's acetabular axis."""
    from hipmodel.geometry import unit_from_angles

    axis = s.acetabular_axis[0, 0].astype(float)
    axis /= np.linalg.norm(axis)
    key = tuple(np.round(axis, 6))
    hemi = _HEMI_CACHE.get(key)
    if hemi is None:
        n = 24
        helper = np.array([0.0, 1.0, 0.0])
        e1 = np.cross(helper, axis)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        th = np.linspace(0, np.pi / 2, n + 1)
        ph = np.arange(4 * n) * (np.pi / (2 * n))
        tt, pp = np.meshgrid(th, ph, indexing="ij")
        local = unit_from_angles(tt, pp).reshape(-1, 3)
        verts = 1.04 * (local @ np.stack([e1, e2, axis]))
        grid = np.arange((n + 1) * 4 * n).reshape(n + 1, 4 * n)
        a, b = grid[:-1], grid[1:]
        a1, b1 = np.roll(a, -1, 1), np.roll(b, -1, 1)
        faces = np.concatenate([
            np.stack([a, b, b1], -1).reshape(-1, 3), np.stack([a, b1, a1], -1).reshape(-1, 3)])
        hemi = _Hemi(verts.astype(np.float32), faces.astype(np.uint32))
        _HEMI_CACHE[key] = hemi
    return hemi.vertices, hemi.faces


#: Fallback service for applications run without their lifespan (started lazily).
viewer_service = ViewerService()


def service_for(app: Any) -> ViewerService:
    """The viewer service of ``app`` (``app.state.viewer``), else the fallback one."""
    service = getattr(getattr(app, "state", None), "viewer", None)
    return service if isinstance(service, ViewerService) else viewer_service
