"""Pure description of the 3D articular-sphere stress scene of one analysis.

Everything here is a function of the stored inputs and results (the JSON contract of
:mod:`app.services.compute`): no server, no I/O. :mod:`app.viewer.service` turns a
:class:`StressScene` into viser scene nodes.

Frames. The science works in the model frame (x down, y posterior, z medial; a right
hip). The viewer shows a world frame with viser's +Z up:

    world X = lateral = −z_model,  world Y = anterior = −y_model,  world Z = superior = −x_model

which is a proper rotation (determinant +1), so nothing is mirrored. A left hip (the
patient record's side) is then mirrored across the sagittal plane (world X → −X), so that
it is seen as it is in the patient, lateral on the viewer's right from the front; the
model itself always computes in the right-hip convention. Lengths are in
units of the head radius r (the sphere has radius 1), the force arrow in units of r per
body weight.

Stress. Vertices are coloured by ``hipmodel.stress.stress_field`` evaluated at the unit
normal of each vertex: p/W_B [m⁻²], or p [MPa] when the body weight is known. Loaded
vertices take a perceptually uniform colour map (viridis), unloaded ones (outside the
acetabular hemisphere or the cosine lobe) a neutral grey, and the necrotic cap, when the
"with necrosis" state is shown, a red that the colour map never produces.

The colour map, vertex colours and legend are in :mod:`app.viewer.colours`, the
sphere's triangulation and the glTF encoding in :mod:`app.viewer.mesh`; their public
names are re-exported here.

Muscles. The second scene kind (bones, muscle tubes and R of a static optimisation
criterion) is described by :mod:`app.viewer.musculoskeletal`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from app.viewer.colours import (
    CAP_COLOUR,
    COLOUR_MAP,
    ZERO_COLOUR,
    _fmt,
    _legend_html,
    colour_lut,
    colour_values,
    srgb_to_linear,
)
from app.viewer.mesh import _circle, glb_bytes, sphere_mesh
from hipmodel.geometry import acetabular_frame, anatomical_to_model, unit_from_angles
from hipmodel.peak import peak_location
from hipmodel.stress import stress_field

__all__ = [
    "CAMERA_FOV",
    "CAMERA_LOOK_AT",
    "CAMERA_POSITION",
    "CAMERA_UP",
    "CAP_COLOUR",
    "COLOUR_MAP",
    "MODEL_TO_WORLD",
    "RESOLUTIONS",
    "ZERO_COLOUR",
    "AxisArrow",
    "SceneOptions",
    "State",
    "StressScene",
    "build_stress_scene",
    "colour_lut",
    "colour_values",
    "glb_bytes",
    "has_necrosis",
    "model_to_world",
    "sphere_mesh",
    "srgb_to_linear",
    "stress_unit",
]

State = Literal["intact", "necrosis"]

#: Rows: world X (lateral), Y (anterior), Z (superior) in model coordinates.
MODEL_TO_WORLD = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])

#: Allowed mesh resolutions: rings per hemisphere (4 × as many segments around).
RESOLUTIONS = (12, 120)

#: Initial view (world frame, units of r): from above like the published top views,
#: tilted 25° towards anterior so the sphere still reads as 3D; as on the report's top
#: map (app.figures), posterior is up and lateral left on the screen. Every scene is
#: normalised, so one view serves all.
CAMERA_POSITION = 6.0 * np.array([0.0, math.cos(math.radians(65)), math.sin(math.radians(65))])
CAMERA_LOOK_AT = np.array([0.0, 0.0, 0.3])
CAMERA_UP = np.array([0.0, 0.0, 1.0])
CAMERA_FOV = math.radians(45.0)


def model_to_world(v: Any) -> NDArray[np.float64]:
    """Model-frame vectors (x down, y posterior, z medial) in the viewer's world frame
    (X lateral, Y anterior, Z superior): ``(−z, −y, −x)``, i.e. ``v @ MODEL_TO_WORLD.T``
    done as a reversal (a 3×3 matmul over many rows is several times slower)."""
    return -np.asarray(v, dtype=float)[..., ::-1]


@dataclasses.dataclass(frozen=True)
class SceneOptions:
    """What the viewer asked for; the cache key of a scene together with the analysis.

    Attributes
    ----------
    resolution : int
        Rings per hemisphere, within :data:`RESOLUTIONS`.
    state : {"intact", "necrosis"}
        Stress of the intact head, or with the necrotic cap unloaded.
    scale : tuple of float or None
        Fixed colour scale ``(min, max)`` in the scene's unit [MPa or m⁻²], or None for
        the automatic scale 0 … p_max of the shown state.
    """

    resolution: int = 48
    state: State = "intact"
    scale: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        lo, hi = RESOLUTIONS
        if not lo <= self.resolution <= hi:
            raise ValueError(f"resolution must be in [{lo}, {hi}] rings, {self.resolution}")
        if self.state not in ("intact", "necrosis"):
            raise ValueError(f"state must be 'intact' or 'necrosis', {self.state!r} was given")
        if self.scale is not None and not self.scale[1] > self.scale[0]:
            raise ValueError(f"scale maximum must exceed its minimum, {self.scale} was given")


@dataclasses.dataclass(frozen=True)
class AxisArrow:
    """A labelled direction drawn from the head centre (world frame, units of r)."""

    name: str
    label: str
    points: NDArray[np.float32]  # (1, 2, 3) start and end
    colour: tuple[int, int, int]


@dataclasses.dataclass(frozen=True, eq=False)
class StressScene:
    """Everything drawn for one analysis in one state (world frame, units of r).

    Attributes
    ----------
    state : {"intact", "necrosis"}
        Which stress distribution is shown.
    vertices : ndarray (n, 3) float32
        Sphere vertices (unit vectors, also the normals).
    faces : ndarray (m, 3) uint32
        Outward triangles.
    stress : ndarray (n,)
        Stress at each vertex in ``unit``.
    vertex_colours : ndarray (n, 4) uint8
        RGBA per vertex.
    unit : str
        "MPa" when the body weight is known, else "m⁻²" (p/W_B).
    scale : (float, float)
        Colour scale ``(min, max)`` in ``unit``.
    p_max : float
        Peak stress of the shown state [unit].
    pole : ndarray (3,)
        Unit vector to the stress pole.
    pole_label : str
        Text of the pole marker.
    pole_in_weight_bearing_area : bool
        Whether the pole lies on the loaded hemisphere.
    peak : ndarray (3,)
        Unit vector to the point of p_max (:func:`hipmodel.peak.peak_location`): the
        pole, the nearest rim point, or the nearest point of the necrotic cap's border.
    peak_where : {"pole", "rim", "cap border"}
        Which of these it is.
    side : {"left", "right"} or None
        The patient's hip; a left hip is drawn mirrored, None is the right-hip
        convention (said in the legend).
    rim : ndarray (k, 2, 3) float32
        Segments of the acetabular rim (slightly outside the sphere).
    cap_outline : ndarray (k, 2, 3) float32 or None
        Border of the necrotic cap, when the analysis has one.
    force : ndarray (1, 2, 3) float32
        Arrow of the resultant force R acting on the head (ends on the surface).
    force_label : str
        Text at the tail of the force arrow.
    acetabular_axis : ndarray (1, 2, 3) float32
        Segment along the acetabular axis of symmetry.
    axes : tuple of AxisArrow
        Anatomical axes superior, lateral, anterior, labelled with the pelvic (model)
        frame axes they are the negatives of (x down, y posterior, z medial).
    camera_position, camera_look_at, camera_up : ndarray (3,)
        Initial view from above.
    legend_html : str
        Colour bar with units and the zero-stress and necrosis swatches.
    """

    state: State
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    stress: NDArray[np.float64]
    vertex_colours: NDArray[np.uint8]
    unit: str
    scale: tuple[float, float]
    p_max: float
    pole: NDArray[np.float64]
    pole_label: str
    pole_in_weight_bearing_area: bool
    peak: NDArray[np.float64]
    peak_where: str
    side: str | None
    rim: NDArray[np.float32]
    cap_outline: NDArray[np.float32] | None
    force: NDArray[np.float32]
    force_label: str
    acetabular_axis: NDArray[np.float32]
    axes: tuple[AxisArrow, ...]
    camera_position: NDArray[np.float64]
    camera_look_at: NDArray[np.float64]
    camera_up: NDArray[np.float64]
    legend_html: str

    def trimesh(self) -> Any:
        """The coloured sphere as a ``trimesh.Trimesh`` (exact normals, no processing).

        Its vertex colours are *linear* RGB (:func:`srgb_to_linear`): glTF vertex
        colours are linear, and sRGB values stored as such render pale.
        """
        import trimesh

        return trimesh.Trimesh(
            vertices=self.vertices,
            faces=self.faces,
            vertex_normals=self.vertices,
            vertex_colors=srgb_to_linear(self.vertex_colours),
            process=False,
        )

    def glb(self) -> bytes:
        """The coloured sphere as binary glTF 2.0, the payload of viser's ``add_glb``.

        Written directly with numpy (positions, normals, linear-RGB vertex colours,
        indices) and a matte, non-metallic material: the same file as
        ``add_mesh_trimesh(self.trimesh())`` would send, several times faster, and with
        glTF's default fully metallic material replaced (it washes the colours out).
        """
        return glb_bytes(self.vertices, self.vertices, srgb_to_linear(self.vertex_colours),
                         self.faces)


def has_necrosis(inputs: Mapping[str, Any], results: Mapping[str, Any]) -> bool:
    """Whether the analysis has a valid necrosis result that can be shown."""
    nec = results.get("necrosis_stress")
    return bool(inputs.get("necrosis")) and isinstance(nec, Mapping) and bool(nec.get("valid"))


def stress_unit(results: Mapping[str, Any]) -> tuple[str, float]:
    """Display unit of the stress and the factor from p/W_B [m⁻²] to it.

    MPa when the body weight is known (the stress block then has ``pmax_mpa``), else
    the normalised p/W_B in m⁻².
    """
    if "pmax_mpa" in results["stress"] and results.get("body_weight_n"):
        return "MPa", float(results["body_weight_n"]) / 1e6
    return "m⁻²", 1.0


def build_stress_scene(
    inputs: Mapping[str, Any], results: Mapping[str, Any], options: SceneOptions | None = None,
    *, side: str | None = None,
) -> StressScene:
    """Build the stress scene of one analysis.

    Parameters
    ----------
    inputs : mapping
        Stored inputs (``ce_deg`` [deg], optional ``necrosis`` {theta_deg, phi_deg,
        size_deg} [deg]).
    results : mapping
        Stored results of the JSON contract (``force.R_components_bw`` [W_B],
        ``stress.pole_vector``, ``stress.p0_bw`` [m⁻²], ``necrosis_stress``, ...).
    options : SceneOptions, optional
        Resolution, state and colour scale; defaults to :class:`SceneOptions()`.
    side : {"left", "right"} or None, optional
        The patient's hip; a left hip is mirrored across the sagittal plane.

    Returns
    -------
    StressScene

    Raises
    ------
    ValueError
        When the necrosis state is asked for an analysis without a valid necrosis
        result.
    """
    options = options or SceneOptions()
    if side not in (None, "left", "right"):
        raise ValueError(f"side must be 'left', 'right' or None, {side!r} was given")
    necrosis = has_necrosis(inputs, results)
    if options.state == "necrosis" and not necrosis:
        raise ValueError("this analysis has no valid necrosis result to show")
    stress = results["necrosis_stress"] if options.state == "necrosis" else results["stress"]
    unit, factor = stress_unit(results)

    frame = np.asarray(acetabular_frame(math.radians(float(inputs["ce_deg"]))), dtype=float)
    axis = frame[2]
    pole = np.asarray(stress["pole_vector"], dtype=float)
    pole /= np.linalg.norm(pole)
    p0 = float(stress["p0_bw"]) * factor

    cap_centre = None
    cap_radius = 0.0
    if necrosis:
        n = inputs["necrosis"]
        cap_centre = anatomical_to_model(
            unit_from_angles(math.radians(float(n["theta_deg"])), math.radians(float(n["phi_deg"])))
        )
        cap_radius = math.radians(float(n["size_deg"]))

    points, faces, _upper = sphere_mesh(options.resolution, frame)
    with_cap = options.state == "necrosis"
    values = stress_field(
        points,
        pole,
        p0,
        axis,
        cap_centre=cap_centre if with_cap else None,
        cap_radius=cap_radius if with_cap else 0.0,
    )
    p_max = float(stress["pmax_bw"]) * factor
    scale = options.scale if options.scale is not None else (0.0, p_max)
    colours = colour_values(values, *scale)
    if with_cap and cap_centre is not None:
        colours[points @ cap_centre > math.cos(cap_radius)] = CAP_COLOUR

    # Force on the head: R points from the acetabulum into the head, so the arrow
    # ends on the surface where −R leaves it and its length is 0.5 r per W_B.
    R = model_to_world(results["force"]["R_components_bw"])
    R_bw = float(np.linalg.norm(R))
    R_hat = R / R_bw
    tip = -R_hat * 1.02
    tail = tip - R_hat * 0.5 * R_bw
    force = np.array([[tail, tip]], dtype=np.float32)

    pole_w = model_to_world(pole)
    in_wba = bool(stress.get("pole_in_weight_bearing_area", float(pole @ axis) >= 0))
    peak = peak_location(
        pole, axis, cap_centre=cap_centre if with_cap else None,
        cap_radius=cap_radius if with_cap else 0.0, pole_in_weight_bearing_area=in_wba,
        pole_in_cap=bool(stress.get("pole_in_cap", False)) if with_cap else False)
    # The label of the peak value sits at the peak (node "/hip/pole_label", at the pole
    # when the peak is there): a pole in the unloaded cap or beyond the rim carries no
    # stress, so p_max is never written on it.
    where = {
        "pole": "",
        "rim": " on the rim (stress pole outside the weight-bearing area)",
        "cap border": " on the border of the necrotic cap (stress pole inside the cap)",
    }[peak.where]
    prefix = "stress pole: " if peak.where == "pole" else ""
    pole_label = f"{prefix}pₘₐₓ = {_fmt(p_max, unit)}{where}"
    if unit == "MPa":
        pole_label += f" (pₘₐₓ/W_B = {float(stress['pmax_bw']):.0f} m⁻²)"

    axis_w = model_to_world(axis)
    acetabular_axis = np.array([[axis_w * 1.0, axis_w * 1.55]], dtype=np.float32)
    axes = tuple(
        AxisArrow(name, label, np.array([[np.zeros(3), d * 1.7]], dtype=np.float32), colour)
        for name, label, d, colour in (
            # labelled with the pelvic (model) frame axis each one is the negative of
            ("lateral", "lateral (−z)", np.array([1.0, 0.0, 0.0]), (200, 40, 40)),
            ("anterior", "anterior (−y)", np.array([0.0, 1.0, 0.0]), (30, 150, 60)),
            ("superior", "superior (−x)", np.array([0.0, 0.0, 1.0]), (40, 80, 210)),
        )
    )

    rim = _circle(model_to_world(axis), math.pi / 2, 1.006)
    cap_outline = (
        _circle(model_to_world(cap_centre), cap_radius, 1.006) if cap_centre is not None else None
    )

    vertices = model_to_world(points)
    peak_w = model_to_world(peak.point)
    faces = np.asarray(faces)
    if side == "left":
        # mirror across the sagittal plane; the flip reverses the triangles' winding, so
        # swap two corners to keep them counter-clockwise seen from outside
        m = np.array([-1.0, 1.0, 1.0])
        vertices, pole_w, peak_w, axis_w = vertices * m, pole_w * m, peak_w * m, axis_w * m
        force = (force * m).astype(np.float32)
        acetabular_axis = (acetabular_axis * m).astype(np.float32)
        rim = (rim * m).astype(np.float32)
        cap_outline = None if cap_outline is None else (cap_outline * m).astype(np.float32)
        axes = tuple(dataclasses.replace(a, points=(a.points * m).astype(np.float32))
                     for a in axes)
        faces = faces[:, [0, 2, 1]]

    return StressScene(
        state=options.state,
        vertices=vertices.astype(np.float32),
        faces=faces.astype(np.uint32),
        stress=values,
        vertex_colours=colours,
        unit=unit,
        scale=(float(scale[0]), float(scale[1])),
        p_max=p_max,
        pole=pole_w,
        pole_label=pole_label,
        pole_in_weight_bearing_area=in_wba,
        peak=peak_w,
        peak_where=peak.where,
        side=side,
        rim=rim,
        cap_outline=cap_outline,
        force=force,
        force_label=f"R/W_B = {R_bw:.2f}",
        acetabular_axis=acetabular_axis,
        axes=axes,
        camera_position=CAMERA_POSITION,
        camera_look_at=CAMERA_LOOK_AT,
        camera_up=CAMERA_UP,
        legend_html=_legend_html(
            (float(scale[0]), float(scale[1])), unit, options.state, necrosis,
            options.scale is None, side,
        ),
    )
