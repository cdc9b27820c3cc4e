"""Drawing the stress scene into a viser ``SceneApi``: the nodes a live browser and the
exported ``.viser`` file share, the lighting, and the relay's provisional camera message.

Split from :mod:`app.viewer.service` (which serves the scenes) and
:mod:`app.viewer.views` (the per-browser controls).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from app.viewer.scene import (
    CAMERA_FOV,
    CAMERA_LOOK_AT,
    CAMERA_POSITION,
    CAMERA_UP,
    SceneOptions,
    StressScene,
    has_necrosis,
)

if TYPE_CHECKING:
    from app.viewer.service import SceneRequest

__all__ = [
    "AMBIENT_INTENSITY",
    "PROVISIONAL_SIZE",
    "Visibility",
    "draw_sphere",
    "draw_stress_scene",
    "initial_options",
    "nice_ceiling",
    "provisional_camera_message",
]

#: Lighting of every scene: viser's default directional lights and an ambient light, no
#: environment map (its reflections wash the colour map out towards white).
AMBIENT_INTENSITY = 1.0


def nice_ceiling(x: float) -> float:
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


def draw_stress_scene(sc: Any, s: StressScene, glb: bytes, vis: Visibility, *,
                      sphere: bool = True) -> None:
    """Add (or replace) the nodes of a stress scene in a viser ``SceneApi``.

    Used for a live client's ``client.scene`` and for the private export server's
    ``server.scene`` alike, so the ``.viser`` file shows what the live viewer shows.
    ``sphere=False`` leaves the sphere node as it is (already sent with these bytes).
    """
    shown = vis.by_node()
    if sphere:
        draw_sphere(sc, glb)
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


def initial_options(request: SceneRequest) -> SceneOptions:
    """What the stress viewer opens on: the necrotic head (the patient's state) when
    the analysis has a valid necrosis result, else the intact head."""
    return SceneOptions(state="necrosis" if has_necrosis(request.inputs, request.results)
                        else "intact")


def draw_sphere(sc: Any, glb: bytes) -> None:
    """The coloured sphere node ``/hip/sphere`` (the scene's glTF, cached with it)."""
    sc.add_glb("/hip/sphere", glb_data=glb, cast_shadow=False, receive_shadow=False)


#: Image size [px] of the relay's provisional camera message: no browser canvas has it.
PROVISIONAL_SIZE = (1, 1)


def provisional_camera_message() -> bytes:
    """The camera message the relay sends for a browser whose viewer is still loading.

    viser builds a client's scene only after the client's first camera message; the
    browser sends it once its bundle has run and its canvas exists. Sending the initial
    view (:data:`~app.viewer.scene.CAMERA_POSITION` …) at once lets the scene be built
    and sent meanwhile; the browser's own messages then replace it. Its image size
    (:data:`PROVISIONAL_SIZE`) tells :class:`app.viewer.views.StressView` it is not the browser's.
    """
    import msgspec

    return msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0],
        "position": [float(v) for v in CAMERA_POSITION], "fov": float(CAMERA_FOV),
        "near": 0.01, "far": 1000.0, "image_height": PROVISIONAL_SIZE[1],
        "image_width": PROVISIONAL_SIZE[0],
        "look_at": [float(v) for v in CAMERA_LOOK_AT],
        "up_direction": [float(v) for v in CAMERA_UP]})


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
