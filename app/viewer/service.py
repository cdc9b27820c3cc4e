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
are immutable, so the id identifies the content. The result page's static picture
(:meth:`ViewerService.preview`) is drawn from the same cached scene, so asking for it
also builds what the websocket sends next.

First picture (issue 14): a relay connection made before the browser's viewer is ready
(:attr:`SceneRequest.early`) gets the sphere alone at once; the controls and the other
nodes follow the browser's own first camera message.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import logging
import secrets
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from typing import Any, Generic, TypeVar

from app.viewer.drawing import AMBIENT_INTENSITY, Visibility, draw_stress_scene, initial_options
from app.viewer.musculoskeletal import MuscleScene, build_muscle_scene
from app.viewer.scene import (
    CAMERA_FOV,
    CAMERA_LOOK_AT,
    CAMERA_POSITION,
    CAMERA_UP,
    SceneOptions,
    StressScene,
    build_stress_scene,
)
from app.viewer.views import MuscleView, StressView

__all__ = [
    "SUBPROTOCOL",
    "SceneRequest",
    "ViewerService",
    "service_for",
    "viewer_service",
]

log = logging.getLogger(__name__)

#: Websocket subprotocol of the bundled viser client (the version is pinned).
SUBPROTOCOL = "viser-v1.1.1"
_TICKET_PATH = "/hipstress/"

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
    early : bool
        The relay connected on the browser's behalf before its viewer was ready (it sent
        a provisional camera message, which is what makes viser report the client):
        the stress sphere is sent alone at once, and the controls and the other nodes
        follow the browser's own first camera message (its canvas is up by then), so
        the first frame the browser draws has a single mesh to prepare.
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
    early: bool = False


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
        self._previews: _LRU[tuple[int, str | None, SceneOptions], bytes] = _LRU(cache_size)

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

    # -- static picture -----------------------------------------------------------------
    def preview(self, request: SceneRequest) -> bytes:
        """PNG of the sphere the live viewer opens on, from its initial camera
        (:mod:`app.viewer.preview`): the result page shows it until the 3D view is
        drawn. Building it also puts the scene in the cache the websocket then uses."""
        from app.viewer.preview import preview_png

        options = initial_options(request)
        return self._previews.get(
            (request.analysis_id, request.side, options),
            lambda: preview_png(self.cache.scene(request, options).scene))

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
            view = MuscleView(self, client, request)
        else:
            view = StressView(self, client, request)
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
    # No environment map in the state every client replays on connect either: the
    # client would start loading and prefiltering the default one before its own
    # scene turns it off.
    server.scene.configure_environment_map(hdri=None)
    server.request_share_url = _no_share  # type: ignore[method-assign]
    # Every scene is normalised (head radius 1, centre at the origin), so one initial
    # view from above serves all; "reset view" returns to it.
    server.initial_camera.position = CAMERA_POSITION
    server.initial_camera.look_at = CAMERA_LOOK_AT
    server.initial_camera.up = CAMERA_UP
    server.initial_camera.fov = CAMERA_FOV
    return server


#: Fallback service for applications run without their lifespan (started lazily).
viewer_service = ViewerService()


def service_for(app: Any) -> ViewerService:
    """The viewer service of ``app`` (``app.state.viewer``), else the fallback one."""
    service = getattr(getattr(app, "state", None), "viewer", None)
    return service if isinstance(service, ViewerService) else viewer_service
