"""The activity scene: R and the stress map over a measured force series, animated.

Description (pure): :class:`ActivitySeries` holds, for the normal and the dysplastic
orientation of docs/activity.md, the articular sphere meshed about that acetabular
axis and, per sample, the cosine-model stress map (§3.1, §3.3), the force arrow and the
labels. Session: :class:`ActivityView` is one browser connection's viser scene with an
orientation dropdown, a sample slider and a Play/Pause button whose background thread
steps through the cycle (stopped when the browser disconnects).

Frame. The series is given in the pelvic frame of Bergmann 2001 (x medial, y anterior,
z superior). The viewer's world frame is the one of :mod:`app.viewer.scene` (X lateral,
Y anterior, Z superior, +Z up), so world = (−x, y, z): the measured force is drawn as
given, anatomically; lengths are in units of the head radius r (sphere radius 1), the
arrow 0.5 r per body weight, ending on the surface where the load leaves the head (as
in the stress view).

Colour scale. Fixed over the whole cycle — 0 … the largest p_max/W_B of the series
(of the shown orientation, or of both on request) [m⁻²] — so that frames compare; the
legend states it. A sample outside the model's validity shows no map: the coloured
sphere is hidden, a plain grey one and the reason are shown instead.
"""

from __future__ import annotations

import dataclasses
import html
import logging
import math
import threading
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.viewer.scene import (
    ZERO_COLOUR,
    colour_lut,
    colour_values,
    glb_bytes,
    sphere_mesh,
    srgb_to_linear,
)
from hipmodel.activity import ActivityResult, OrientationSeries
from hipmodel.stress import pelvic_to_acetabular, stress_field

__all__ = ["ANIMATION_RINGS", "PLAY_FPS", "CYCLE_FRAMES", "ORIENTATIONS", "ActivityFrame",
           "ActivitySeries", "ActivityView", "pelvic_to_world", "play_stride"]

log = logging.getLogger(__name__)

#: Rings per hemisphere of the animated sphere: every frame sends the coloured mesh
#: (≈ 250 kB at 24 rings, against ≈ 1 MB at the stress view's 48).
ANIMATION_RINGS = 24
#: Frames per second while playing, and the most frames one cycle takes (longer series
#: are stepped through with a stride, so a cycle plays in at most CYCLE_FRAMES / PLAY_FPS
#: seconds; the slider still reaches every sample).
PLAY_FPS = 10.0
CYCLE_FRAMES = 80
#: Orientation keys and their labels' stem.
ORIENTATIONS = ("normal", "dysplastic")
#: World frame of the viewer from the pelvic frame (x medial → −X lateral).
_PELVIC_TO_WORLD = np.array([-1.0, 1.0, 1.0])
#: Initial view: from superior, posterior and medial, where both orientations' loaded
#: hemispheres face (the acetabular axes are about (−0.34, −0.61, 0.71) normal and
#: (−0.34, −0.93, 0.16) dysplastic in the world frame), high enough to see R.
CAMERA_POSITION = 6.0 * np.array([-0.3, -0.75, 0.6]) / np.linalg.norm([-0.3, -0.75, 0.6])
CAMERA_LOOK_AT = np.array([0.0, 0.0, 0.2])
#: Axes drawn from the head centre: world direction, label (the pelvic axis), colour.
AXES = (("lateral", "lateral (−x)", (1.0, 0.0, 0.0), (200, 40, 40)),
        ("anterior", "anterior (y)", (0.0, 1.0, 0.0), (30, 150, 60)),
        ("superior", "superior (z)", (0.0, 0.0, 1.0), (40, 80, 210)))
R_COLOUR = (240, 120, 20)
BLANK_COLOUR = (110, 110, 110)
_REASONS = {
    "not_a_number": "the file has no number for this sample",
    "zero_force": "the force is zero",
    "force_outside_acetabulum": "the load points at or beyond the acetabular rim",
    "weight_bearing_area_too_small": "the weight-bearing area is too small",
}


def pelvic_to_world(v: Any) -> NDArray[np.float64]:
    """Pelvic-frame vectors (x medial, y anterior, z superior) in the viewer's world
    frame (X lateral, Y anterior, Z superior)."""
    return np.asarray(v, dtype=float) * _PELVIC_TO_WORLD


def play_stride(n: int) -> int:
    """Samples advanced per frame while playing a series of ``n`` samples."""
    return max(1, math.ceil(n / CYCLE_FRAMES))


def _basis(beta: float, gamma: float) -> NDArray[np.float64]:
    """Rows e1, e2, e3 (the axis) of the acetabular frame in pelvic coordinates:
    :func:`hipmodel.stress.pelvic_to_acetabular` is ``a = A F``, and applied to the
    identity's rows it returns Aᵀ."""
    return np.asarray(pelvic_to_acetabular(np.eye(3), beta, gamma), dtype=float).T


@dataclasses.dataclass(frozen=True, eq=False)
class _Sphere:
    points: NDArray[np.float64]  # unit vectors, pelvic frame
    vertices: NDArray[np.float32]  # world frame
    faces: NDArray[np.uint32]
    axis: NDArray[np.float64]  # pelvic frame
    rim: NDArray[np.float32]  # world line segments
    axis_line: NDArray[np.float32]  # world


def _sphere(beta: float, gamma: float) -> _Sphere:
    A = _basis(beta, gamma)
    points, faces, _upper = sphere_mesh(ANIMATION_RINGS, A)
    vertices = pelvic_to_world(points)
    faces = np.asarray(faces)
    # (−x, y, z) is a reflection of the coordinates: swap two corners so that the
    # triangles stay counter-clockwise seen from outside.
    faces = faces[:, [0, 2, 1]]
    phi = np.linspace(0.0, 2 * np.pi, 129)
    ring = pelvic_to_world(1.006 * (np.cos(phi)[:, None] * A[0] + np.sin(phi)[:, None] * A[1]))
    rim = np.stack([ring[:-1], ring[1:]], axis=1).astype(np.float32)
    axis_w = pelvic_to_world(A[2])
    return _Sphere(points, vertices.astype(np.float32), faces.astype(np.uint32), A[2],
                   rim, np.array([[axis_w, 1.55 * axis_w]], dtype=np.float32))


@dataclasses.dataclass(frozen=True, eq=False)
class ActivityFrame:
    """What one sample of one orientation draws (world frame, units of r).

    Attributes
    ----------
    index : int
    valid : bool
        Whether the stress model is valid for this sample; without it there is no map.
    reason : str
        ``""`` or the series' reason (``force_outside_acetabulum`` …).
    colours : ndarray (n, 4) uint8 or None
        Vertex colours (sRGB) of the sphere; None for an invalid sample.
    force : ndarray (1, 2, 3) float32 or None
        Tail and tip of the R arrow; None without a finite, non-zero force.
    pole : ndarray (3,) or None
        Stress pole (unit vector), None when invalid.
    summary : str
        Markdown of t, R/W_B, p_max/W_B, Θ and ϑ_Ra, or the reason.
    """

    index: int
    valid: bool
    reason: str
    colours: NDArray[np.uint8] | None
    force: NDArray[np.float32] | None
    pole: NDArray[np.float64] | None
    summary: str


class ActivitySeries:
    """The animated scene of one computed activity (both orientations).

    Parameters
    ----------
    result : ActivityResult
        The computed series (:func:`hipmodel.activity.activity_stress`).
    F_pbw : ndarray (n, 3)
        The measured force on the femoral head, pelvic frame [% body weight].
    betas_deg : dict
        β of each orientation [deg]; ``gamma_deg`` γ [deg].
    time_column : str
        Header of the time column (shown with t).
    """

    def __init__(self, result: ActivityResult, F_pbw: NDArray[np.float64],
                 betas_deg: dict[str, float], gamma_deg: float, time_column: str = "t") -> None:
        self.result = result
        self.F_bw = np.asarray(F_pbw, dtype=float).reshape(-1, 3) / 100.0
        self.betas_deg = dict(betas_deg)
        self.gamma_deg = float(gamma_deg)
        self.time_column = time_column
        self.n = len(result.t)

    def series(self, orientation: str) -> OrientationSeries:
        """The stress series of ``orientation`` ("normal" or "dysplastic")."""
        if orientation not in ORIENTATIONS:
            raise ValueError(f"orientation must be one of {ORIENTATIONS}, got {orientation!r}")
        s: OrientationSeries = getattr(self.result, orientation)
        return s

    @cached_property
    def _spheres(self) -> dict[str, _Sphere]:
        g = math.radians(self.gamma_deg)
        return {o: _sphere(math.radians(self.betas_deg[o]), g) for o in ORIENTATIONS}

    def sphere(self, orientation: str) -> _Sphere:
        self.series(orientation)  # validates the name
        return self._spheres[orientation]

    def peak(self, orientation: str) -> float | None:
        """Largest p_max/W_B of the cycle [m⁻²], None when no sample is valid."""
        p = self.series(orientation).p_max
        return float(np.nanmax(p)) if np.isfinite(p).any() else None

    def scale(self, orientation: str, both: bool = False) -> float:
        """Top of the fixed colour scale [m⁻²]: the cycle's largest p_max/W_B of this
        orientation (or of both)."""
        peaks = [self.peak(o) for o in (ORIENTATIONS if both else (orientation,))]
        values = [p for p in peaks if p is not None and p > 0]
        return max(values) if values else 1.0

    def start_index(self) -> int:
        """The sample the view opens on: the normal orientation's peak stress (else the
        peak R/W_B, else the first sample)."""
        for values in (self.result.normal.p_max, self.result.R_bw):
            if np.isfinite(values).any():
                return int(np.nanargmax(values))
        return 0

    def force_arrow(self, k: int) -> NDArray[np.float32] | None:
        """The R arrow of sample k: direction of the measured force on the head, 0.5 r
        per W_B, its tip on the surface where the load leaves the head."""
        F = pelvic_to_world(self.F_bw[k])
        mag = float(np.linalg.norm(F))
        if not math.isfinite(mag) or mag == 0.0:
            return None
        u = F / mag
        tip = -u * 1.02
        return np.array([[tip - u * 0.5 * mag, tip]], dtype=np.float32)

    def frame(self, orientation: str, k: int, *, both: bool = False) -> ActivityFrame:
        """Sample ``k`` of ``orientation`` on the fixed scale of the cycle."""
        if not 0 <= k < self.n:
            raise ValueError(f"sample must be in 0 … {self.n - 1}, got {k}")
        s = self.series(orientation)
        t = float(self.result.t[k])
        R = float(self.result.R_bw[k])
        head = (f"**sample {k} of 0 … {self.n - 1}** · {html.escape(self.time_column)} = "
                + (f"{t:g}" if math.isfinite(t) else "–")
                + f" · {100.0 * k / max(1, self.n - 1):.0f} % of the series")
        force = self.force_arrow(k)
        r_text = f"R/W_B = {R:.2f}" if math.isfinite(R) else "R/W_B: –"
        if not bool(s.valid[k]):
            reason = str(s.reason[k])
            why = _REASONS.get(reason, reason.replace("_", " "))
            summary = (f"{head}  \n{r_text}  \n**Not valid** ({orientation}): {why} — "
                       "outside the model's validity, no stress map.")
            return ActivityFrame(k, False, reason, None, force, None, summary)
        sphere = self.sphere(orientation)
        ta, pa = float(s.pole_theta[k]), float(s.phi_ra[k])
        A = _basis(math.radians(self.betas_deg[orientation]), math.radians(self.gamma_deg))
        pole_a = np.array([math.sin(ta) * math.cos(pa), math.sin(ta) * math.sin(pa),
                           math.cos(ta)])
        pole = pole_a @ A  # pelvic frame
        values = stress_field(sphere.points, pole, float(s.p0[k]), sphere.axis)
        colours = colour_values(values, 0.0, self.scale(orientation, both))
        summary = (f"{head}  \n{r_text} · pₘₐₓ/W_B = {float(s.p_max[k]):.0f} m⁻²  \n"
                   f"Θ = {math.degrees(ta):.1f}° (pole from the acetabular axis) · "
                   f"ϑ_Ra = {math.degrees(float(s.theta_ra[k])):.1f}°")
        return ActivityFrame(k, True, "", colours, force, pelvic_to_world(pole), summary)

    def glb(self, orientation: str, frame: ActivityFrame) -> bytes:
        """The coloured sphere of a valid frame as binary glTF."""
        if frame.colours is None:
            raise ValueError("an invalid sample has no stress map")
        sphere = self.sphere(orientation)
        return glb_bytes(sphere.vertices, sphere.vertices, srgb_to_linear(frame.colours),
                         sphere.faces)

    def legend_html(self, orientation: str, both: bool = False) -> str:
        """Colour bar of the fixed scale, with its unit and what fixes it."""
        lut = colour_lut()
        stops = ", ".join(
            f"rgb({r},{g},{b}) {10 * i}%"
            for i, (r, g, b, _) in enumerate(lut[np.linspace(0, 255, 11).astype(int)]))
        top = self.scale(orientation, both)
        ticks = "".join(f"<span>{f * top:.0f}</span>" for f in (0.0, 0.5, 1.0))
        whose = "both orientations" if both else f"the {orientation} orientation"
        swatch = ('<span style="display:inline-block;width:0.9em;height:0.9em;'
                  'vertical-align:middle;border:1px solid #666;background:rgb({},{},{})">'
                  "</span>")
        return (
            '<div style="font:13px/1.35 system-ui,sans-serif;padding:2px 0">'
            "<div><b>Contact stress p/W<sub>B</sub> [m⁻²]</b></div>"
            '<div style="height:14px;border:1px solid #666;'
            f'background:linear-gradient(to right, {stops})"></div>'
            f'<div style="display:flex;justify-content:space-between">{ticks}</div>'
            f"<div>fixed scale over the cycle: 0 … {top:.0f} m⁻², the largest "
            f"p<sub>max</sub>/W<sub>B</sub> of {whose}</div>"
            f"<div>{swatch.format(*ZERO_COLOUR[:3])} no contact stress; "
            f"{swatch.format(*BLANK_COLOUR)} sample outside the model's validity (no map)"
            "</div><div>orange arrow: R on the head (0.5 r per W<sub>B</sub>); black circle: "
            "acetabular rim; red ball: stress pole</div>"
            "<div>pelvic frame of Bergmann 2001, shown as given (X lateral = −x)</div>"
            "</div>")


class ActivityView:
    """One browser connection's activity scene: orientation, sample slider, Play/Pause.

    ``request.activity`` is the :class:`~app.services.activity_store.KeptActivity` the
    relay authorised. The play thread is started by Play and ended by Pause or by
    :meth:`close` (the service calls it when the client disconnects).
    """

    def __init__(self, service: Any, client: Any, request: Any) -> None:
        kept = request.activity
        self.service = service
        self.client = client
        self.request = request
        self.series = ActivitySeries(
            kept.result(), kept.F_pbw,
            {"normal": kept.beta_normal_deg, "dysplastic": kept.beta_dysplastic_deg},
            kept.gamma_deg, kept.time_column)
        self.gui: dict[str, Any] = {}
        self.sphere_handle: Any = None
        self.drawn_orientation: str | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.frames_drawn = 0

    # GUI ---------------------------------------------------------------------------
    def _labels(self) -> dict[str, str]:
        b = self.series.betas_deg
        return {o: f"{o} (β {b[o]:g}°)" for o in ORIENTATIONS}

    def setup(self) -> None:
        from app.viewer.drawing import AMBIENT_INTENSITY

        gui = self.client.gui
        gui.configure_theme(show_share_button=False, show_logo=False, control_width="medium",
                            brand_color=(33, 102, 172))
        self.client.scene.configure_environment_map(hdri=None)
        self.client.scene.add_light_ambient("/light/ambient", intensity=AMBIENT_INTENSITY)
        kept = self.request.activity
        gui.add_markdown(f"**Activity: {html.escape(kept.name)}** — {self.series.n} samples; "
                         "contact stress over the cycle")
        g = self.gui
        labels = self._labels()
        g["orientation"] = gui.add_dropdown(
            "Orientation", tuple(labels.values()), initial_value=labels["normal"],
            hint=f"acetabulum rotated by β about x, then γ {self.series.gamma_deg:g}° about z")
        g["sample"] = gui.add_slider(
            "Sample", min=0, max=max(1, self.series.n - 1), step=1,
            initial_value=self.series.start_index(),
            hint=f"sample index; {self.series.time_column} is shown below")
        g["play"] = gui.add_button("Play", hint=f"step through the cycle at {PLAY_FPS:g} "
                                   "frames per second (Pause stops)")
        g["scale"] = gui.add_dropdown(
            "Colour scale", ("this orientation's cycle maximum", "both orientations' maximum"),
            initial_value="this orientation's cycle maximum",
            hint="fixed over the cycle; both: one scale to compare normal and dysplastic")
        g["status"] = gui.add_markdown("")
        g["legend"] = gui.add_html("")
        g["orientation"].on_update(lambda _e: self.draw(new_scale=True))
        g["scale"].on_update(lambda _e: self.draw(new_scale=True))
        g["sample"].on_update(lambda _e: self.draw())
        g["play"].on_click(lambda _e: self.toggle_play())
        for name, label, d, colour in AXES:
            end = 1.7 * np.array(d)
            self.client.scene.add_arrows(f"/activity/axes/{name}",
                                         np.array([[np.zeros(3), end]], dtype=np.float32),
                                         colour, shaft_radius=0.012, head_radius=0.04,
                                         head_length=0.1)
            self.client.scene.add_label(f"/activity/axes/{name}_label", label, position=end,
                                        anchor="center-left")
        self.draw(new_scale=True)
        # position first: setting it shifts look_at along (viser's CameraHandle)
        self.client.camera.position = CAMERA_POSITION
        self.client.camera.look_at = CAMERA_LOOK_AT
        self.client.camera.up_direction = (0.0, 0.0, 1.0)

    def orientation(self) -> str:
        value = str(self.gui["orientation"].value)
        return next((o for o, label in self._labels().items() if label == value), "normal")

    def _both(self) -> bool:
        return str(self.gui["scale"].value).startswith("both")

    # Scene -------------------------------------------------------------------------
    def draw(self, new_scale: bool = False) -> None:
        """Draw the slider's sample of the chosen orientation."""
        with self._lock:
            try:
                self._draw(new_scale)
            except Exception:  # noqa: BLE001 - a bad series must not kill the viewer
                log.exception("activity frame failed")
                self.gui["status"].content = "This sample cannot be shown in 3D."

    def _draw(self, new_scale: bool) -> None:
        o = self.orientation()
        both = self._both()
        k = min(max(int(self.gui["sample"].value), 0), self.series.n - 1)
        f = self.series.frame(o, k, both=both)
        sc = self.client.scene
        with self.client.atomic():
            if self.drawn_orientation != o:
                sphere = self.series.sphere(o)
                sc.add_line_segments("/activity/rim", sphere.rim, (25, 25, 25), thickness=0.018)
                sc.add_line_segments("/activity/axis", sphere.axis_line, (90, 90, 90),
                                     thickness=0.012)
                sc.add_label("/activity/axis_label", "acetabular axis",
                             position=sphere.axis_line[0, 1], anchor="center-left")
                self.drawn_orientation = o
            if f.valid:
                self.sphere_handle = sc.add_glb("/activity/sphere",
                                                glb_data=self.series.glb(o, f),
                                                cast_shadow=False, receive_shadow=False)
                sc.add_icosphere("/activity/blank", radius=0.995, color=BLANK_COLOUR,
                                 subdivisions=3, visible=False, cast_shadow=False,
                                 receive_shadow=False)
                assert f.pole is not None
                sc.add_icosphere("/activity/pole", radius=0.045, color=(230, 30, 30),
                                 position=f.pole * 1.0, subdivisions=3, cast_shadow=False,
                                 receive_shadow=False, visible=bool(f.pole @ self._axis(o) >= 0))
                sc.add_label("/activity/message", "", position=(0.0, 0.0, 1.3), visible=False)
            else:
                if self.sphere_handle is not None:
                    self.sphere_handle.visible = False
                sc.add_icosphere("/activity/blank", radius=0.995, color=BLANK_COLOUR,
                                 subdivisions=3, cast_shadow=False, receive_shadow=False)
                sc.add_icosphere("/activity/pole", radius=0.045, color=(230, 30, 30),
                                 visible=False)
                sc.add_label("/activity/message",
                             f"sample {k}: not valid ({f.reason.replace('_', ' ')}), no map",
                             position=(0.0, 0.0, 1.3), anchor="bottom-center")
            if f.force is not None:
                sc.add_arrows("/activity/R", f.force, R_COLOUR, shaft_radius=0.03,
                              head_radius=0.08, head_length=0.2)
                R = float(self.series.result.R_bw[k])
                sc.add_label("/activity/R_label", f"R/W_B = {R:.2f}", position=f.force[0, 0],
                             anchor="bottom-center")
            else:
                sc.add_arrows("/activity/R", np.zeros((1, 2, 3), np.float32), R_COLOUR,
                              visible=False)
                sc.add_label("/activity/R_label", "", position=(0.0, 0.0, 0.0), visible=False)
        self.gui["status"].content = f.summary
        if new_scale:
            self.gui["legend"].content = self.series.legend_html(o, both)
        self.frames_drawn += 1

    def _axis(self, orientation: str) -> NDArray[np.float64]:
        return pelvic_to_world(self.series.sphere(orientation).axis)

    # Animation -----------------------------------------------------------------------
    @property
    def playing(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def toggle_play(self) -> None:
        if self.playing:
            self.pause()
            return
        self._stop.clear()
        self._thread = threading.Thread(target=self._play, name="activity-play", daemon=True)
        self._thread.start()
        self.gui["play"].label = "Pause"

    def pause(self) -> None:
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
        if "play" in self.gui:
            self.gui["play"].label = "Play"

    def _play(self) -> None:
        stride = play_stride(self.series.n)
        while not self._stop.wait(1.0 / PLAY_FPS):
            k = (int(self.gui["sample"].value) + stride) % self.series.n
            try:
                self.gui["sample"].value = k  # its callback draws the sample
            except Exception:  # noqa: BLE001 - the client has gone: stop quietly
                return

    def close(self) -> None:
        """End the play thread (the browser has disconnected)."""
        self._stop.set()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)
        self._thread = None
