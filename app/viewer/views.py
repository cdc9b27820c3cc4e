"""The controls and scene nodes of one browser connection: the stress sphere
(:class:`StressView`) and the musculoskeletal scene (:class:`MuscleView`); the activity
animation is :class:`app.viewer.activity.ActivityView`. Created by
:class:`app.viewer.service.ViewerService` when viser reports a client.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
from typing import TYPE_CHECKING, Any

import numpy as np

from app.viewer.drawing import (
    AMBIENT_INTENSITY,
    PROVISIONAL_SIZE,
    Visibility,
    draw_sphere,
    draw_stress_scene,
    initial_options,
    nice_ceiling,
)
from app.viewer.musculoskeletal import BONE_COLOUR, R_COLOUR, MuscleScene
from app.viewer.scene import (
    RESOLUTIONS,
    SceneOptions,
    State,
    StressScene,
    has_necrosis,
    stress_unit,
)

if TYPE_CHECKING:
    from app.viewer.service import SceneRequest, ViewerService

__all__ = ["MuscleView", "StressView"]

log = logging.getLogger(__name__)

# Labels of the GUI controls (the tests look for them).
_STATE_LABELS = {"intact": "intact", "necrosis": "with necrosis"}

#: How long an early connection waits for the browser's first camera message before
#: it sends the controls and the rest of the scene anyway [s].
_EARLY_WAIT_S = 20.0

#: Preset views of the stress sphere (camera position, up direction) in the world frame
#: (X lateral of a right hip, Y anterior, Z superior), looking at the sphere's centre.
PRESET_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "Front": ((0.0, 6.0, 0.3), (0.0, 0.0, 1.0)),
    "Top": ((0.0, 0.05, 6.3), (0.0, 0.0, 1.0)),
    "Lateral": ((6.0, 0.0, 0.3), (0.0, 0.0, 1.0)),
}
_PRESET_LOOK_AT = (0.0, 0.0, 0.3)


def preset_camera(name: str, side: str | None) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Camera position and up direction of the preset view ``name`` (a left hip is drawn
    mirrored, so its lateral side is −X)."""
    position, up = PRESET_VIEWS[name]
    if side == "left":
        position = (-position[0], position[1], position[2])
    return position, up


class StressView:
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
        self.fixed_default = nice_ceiling(max(peaks))
        self.options = initial_options(request)
        self._lock = threading.Lock()
        self.gui: dict[str, Any] = {}
        self._sent_glb: bytes | None = None  # the sphere bytes the client has
        self._controls_pending = False

    # GUI ---------------------------------------------------------------------------
    def setup(self) -> None:
        self.client.scene.configure_environment_map(hdri=None)
        self.client.scene.add_light_ambient("/light/ambient", intensity=AMBIENT_INTENSITY)
        if not self.request.early:
            self._setup_controls()
            return
        # The sphere first and alone; the rest once the browser's canvas is up.
        with contextlib.suppress(ValueError):  # the controls report it
            glb = self.service.cache.scene(self.request, self.options).glb
            with self.client.atomic():
                draw_sphere(self.client.scene, glb)
            self._sent_glb = glb
        self._controls_pending = True
        self.client.camera.on_update(self._on_camera)
        # the browser's camera may have come while this ran, before the callback was on
        self._on_camera(self.client.camera)
        timer = threading.Timer(_EARLY_WAIT_S, self._finish_setup)
        timer.daemon = True
        timer.start()

    def _on_camera(self, camera: Any) -> None:
        if (camera.image_width, camera.image_height) != PROVISIONAL_SIZE:
            self._finish_setup()  # the browser's own camera: its canvas is up

    def _finish_setup(self) -> None:
        with self._lock:
            if not self._controls_pending:
                return
            self._controls_pending = False
        self._setup_controls()

    def _setup_controls(self) -> None:
        gui = self.client.gui
        gui.configure_theme(
            show_share_button=False, show_logo=False, control_width="medium",
            brand_color=(33, 102, 172),
        )
        title = self.request.title or f"Analysis {self.request.analysis_id}"
        gui.add_markdown(f"**{title}** — contact stress on the articular sphere")
        g = self.gui
        g["view"] = gui.add_button_group(
            "View", tuple(PRESET_VIEWS), hint="from the front, from above, from the "
            "lateral side (drag or one finger rotates, two fingers zoom and pan)")
        g["view"].on_click(lambda event: self.show_view(str(event.target.value)))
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

    def show_view(self, name: str) -> None:
        """Turn the camera to the preset view ``name`` (:data:`PRESET_VIEWS`)."""
        if name not in PRESET_VIEWS:
            return
        position, up = preset_camera(name, self.request.side)
        cam = self.client.camera
        with self.client.atomic():
            cam.up_direction = up
            cam.look_at = _PRESET_LOOK_AT
            cam.position = position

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
            draw_stress_scene(self.client.scene, s, glb, self._visibility(),
                              sphere=glb is not self._sent_glb)
        self._sent_glb = glb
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


class MuscleView:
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
