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

Muscles. The second scene kind (bones, muscle tubes and R of a static optimisation
criterion) is described by :mod:`app.viewer.musculoskeletal`.
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Mapping
from functools import lru_cache
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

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

#: Name of the matplotlib colour map used for the stress (perceptually uniform).
COLOUR_MAP = "viridis"
#: RGBA of vertices that carry no stress (grey: not part of the colour map).
ZERO_COLOUR = (165, 165, 165, 255)
#: RGBA of the necrotic (non-weight-bearing) cap in the "with necrosis" state.
CAP_COLOUR = (215, 48, 39, 255)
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

_RIM_EPS = 1e-9  # nudges the duplicated rim rings to their side of the rim [rad]


def model_to_world(v: Any) -> NDArray[np.float64]:
    """Model-frame vectors (x down, y posterior, z medial) in the viewer's world frame
    (X lateral, Y anterior, Z superior): ``(−z, −y, −x)``, i.e. ``v @ MODEL_TO_WORLD.T``
    done as a reversal (a 3×3 matmul over many rows is several times slower)."""
    return -np.asarray(v, dtype=float)[..., ::-1]


@lru_cache(maxsize=4)
def colour_lut(name: str = COLOUR_MAP, n: int = 256) -> NDArray[np.uint8]:
    """RGBA lookup table (n, 4) of a matplotlib colour map, lowest value first."""
    import matplotlib

    lut = matplotlib.colormaps[name](np.linspace(0.0, 1.0, n))
    out = np.asarray(np.rint(lut * 255), dtype=np.uint8)
    out.flags.writeable = False
    return out


def _srgb_table() -> NDArray[np.uint8]:
    c = np.arange(256) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.asarray(np.rint(lin * 255), dtype=np.uint8)


_SRGB_TO_LINEAR = _srgb_table()


def srgb_to_linear(rgba: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """sRGB-encoded RGBA uint8 to linear-light RGBA uint8 (alpha unchanged)."""
    rgba = np.asarray(rgba, dtype=np.uint8)
    out = _SRGB_TO_LINEAR[rgba]
    out[..., 3] = rgba[..., 3]
    return out


def colour_values(
    values: NDArray[np.float64], vmin: float, vmax: float, *, lut: NDArray[np.uint8] | None = None
) -> NDArray[np.uint8]:
    """RGBA colours (n, 4) of stress values on the scale ``[vmin, vmax]``.

    Values ≤ 0 (no contact) get :data:`ZERO_COLOUR`; loaded values are clipped to the
    scale, so ``vmax`` and above take the top colour of the map.
    """
    lut = colour_lut() if lut is None else lut
    span = vmax - vmin if vmax > vmin else 1.0
    t = np.clip((values - vmin) / span, 0.0, 1.0)
    idx = np.rint(t * (len(lut) - 1)).astype(np.intp)
    colours = lut[idx].copy()
    colours[values <= 0.0] = ZERO_COLOUR
    return colours


@lru_cache(maxsize=16)
def _local_sphere(
    n_rings: int,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Grid of :func:`sphere_mesh` in acetabular coordinates (axis = +z), cached."""
    n_phi = 4 * n_rings
    half = np.pi / 2
    theta_up = np.linspace(0.0, half - _RIM_EPS, n_rings + 1)
    theta_low = np.linspace(half + _RIM_EPS, np.pi, n_rings + 1)
    theta = np.concatenate([theta_up, theta_low])
    phi = np.arange(n_phi) * (2 * np.pi / n_phi)
    st, ct = np.sin(theta)[:, None], np.cos(theta)[:, None]
    grid3 = np.empty((len(theta), n_phi, 3))
    grid3[..., 0] = st * np.cos(phi)
    grid3[..., 1] = st * np.sin(phi)
    grid3[..., 2] = ct
    local = grid3.reshape(-1, 3)

    rows = 2 * (n_rings + 1)
    grid = np.arange(rows * n_phi).reshape(rows, n_phi)
    # Quads between consecutive rings of the same hemisphere only (no face crosses
    # the rim).
    ring = np.r_[np.arange(n_rings), np.arange(n_rings) + n_rings + 1]
    a = grid[ring]
    b = grid[ring + 1]
    a1 = np.roll(a, -1, axis=1)
    b1 = np.roll(b, -1, axis=1)
    # θ grows downwards from the axis and φ anticlockwise about it: (a, b, b1) is
    # counter-clockwise seen from outside.
    faces = np.concatenate([np.stack([a, b, b1], -1).reshape(-1, 3),
                            np.stack([a, b1, a1], -1).reshape(-1, 3)])
    upper = np.zeros(rows * n_phi, dtype=bool)
    upper[: (n_rings + 1) * n_phi] = True
    for arr in (local, faces, upper):
        arr.flags.writeable = False
    return local, faces, upper


def sphere_mesh(
    n_rings: int, frame: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Unit sphere meshed as two latitude–longitude hemispheres about ``frame[2]``.

    The grid's pole is the acetabular axis, so the acetabular rim is a ring of vertices
    and the boundary of the weight-bearing area stays sharp: the rim ring is duplicated,
    one copy belongs to the loaded hemisphere and one to the unloaded one.

    Parameters
    ----------
    n_rings : int
        Rings per hemisphere; the grid has ``4 n_rings`` segments around, so cells are
        square at the rim (cell size 90°/n_rings).
    frame : ndarray, shape (3, 3)
        Rows e1, e2, e3 (axis) of the acetabular frame in model coordinates.

    Returns
    -------
    vertices : ndarray, shape (2 (n_rings + 1) 4 n_rings, 3)
        Unit vectors in the model frame (also the vertex normals).
    faces : ndarray, shape (2 · 2 n_rings · 4 n_rings, 3)
        Counter-clockwise (outward) triangles, indices into ``vertices`` (read-only).
    upper : ndarray of bool
        Whether a vertex belongs to the acetabular (loaded) hemisphere (read-only).
    """
    local, faces, upper = _local_sphere(int(n_rings))
    f = np.asarray(frame, dtype=float)
    # rows of frame are the local axes in model coordinates
    vertices = local @ f
    return vertices, faces, upper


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


def glb_bytes(
    positions: NDArray[np.float32],
    normals: NDArray[np.float32],
    colours: NDArray[np.uint8],
    faces: NDArray[np.uint32],
) -> bytes:
    """Binary glTF of one indexed triangle mesh with per-vertex RGBA colours.

    Parameters
    ----------
    positions, normals : ndarray (n, 3)
        Vertex positions and unit normals [scene units].
    colours : ndarray (n, 4) uint8
        Linear-RGB vertex colours with alpha (normalised integers).
    faces : ndarray (m, 3)
        Counter-clockwise triangles.
    """
    import json
    import struct

    pos = np.ascontiguousarray(positions, dtype="<f4")
    nrm = np.ascontiguousarray(normals, dtype="<f4")
    col = np.ascontiguousarray(colours, dtype=np.uint8)
    idx = np.ascontiguousarray(faces, dtype="<u4").reshape(-1)
    blobs = [idx.tobytes(), pos.tobytes(), nrm.tobytes(), col.tobytes()]
    offsets = np.cumsum([0] + [len(b) for b in blobs[:-1]]).tolist()  # all 4-aligned
    n = len(pos)
    views = [
        {"buffer": 0, "byteOffset": offsets[0], "byteLength": len(blobs[0]), "target": 34963},
        {"buffer": 0, "byteOffset": offsets[1], "byteLength": len(blobs[1]), "target": 34962},
        {"buffer": 0, "byteOffset": offsets[2], "byteLength": len(blobs[2]), "target": 34962},
        {"buffer": 0, "byteOffset": offsets[3], "byteLength": len(blobs[3]), "target": 34962},
    ]
    accessors = [
        {"bufferView": 0, "componentType": 5125, "count": int(idx.size), "type": "SCALAR"},
        {"bufferView": 1, "componentType": 5126, "count": n, "type": "VEC3",
         "min": pos.min(axis=0).tolist(), "max": pos.max(axis=0).tolist()},
        {"bufferView": 2, "componentType": 5126, "count": n, "type": "VEC3"},
        {"bufferView": 3, "componentType": 5121, "normalized": True, "count": n,
         "type": "VEC4"},
    ]
    doc = {
        "asset": {"version": "2.0", "generator": "hipstress viewer"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "articular sphere"}],
        "meshes": [{"name": "articular sphere", "primitives": [{
            "attributes": {"POSITION": 1, "NORMAL": 2, "COLOR_0": 3},
            "indices": 0, "material": 0, "mode": 4}]}],
        "materials": [{"name": "stress", "pbrMetallicRoughness": {
            "baseColorFactor": [1.0, 1.0, 1.0, 1.0], "metallicFactor": 0.0,
            "roughnessFactor": 0.75}}],
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": sum(len(b) for b in blobs)}],
    }
    chunk = json.dumps(doc, separators=(",", ":")).encode()
    chunk += b" " * (-len(chunk) % 4)  # JSON chunks are space-padded to 4 bytes
    binary = b"".join(blobs)
    binary += b"\0" * (-len(binary) % 4)
    total = 12 + 8 + len(chunk) + 8 + len(binary)
    return b"".join([
        struct.pack("<4sII", b"glTF", 2, total),
        struct.pack("<I4s", len(chunk), b"JSON"), chunk,
        struct.pack("<I4s", len(binary), b"BIN\0"), binary,
    ])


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


def _fmt(value: float, unit: str) -> str:
    return f"{value:.2f} MPa" if unit == "MPa" else f"{value:.0f} m⁻²"


def _circle(
    centre: NDArray[np.float64], radius: float, scale: float, n: int = 128
) -> NDArray[np.float32]:
    """Segments of the circle at angular ``radius`` [rad] about unit ``centre``."""
    c = centre / np.linalg.norm(centre)
    helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(c, helper)
    u /= np.linalg.norm(u)
    v = np.cross(c, u)
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    pts = scale * (
        np.cos(radius) * c
        + np.sin(radius) * (np.cos(t)[:, None] * u + np.sin(t)[:, None] * v)
    )
    return np.stack([pts[:-1], pts[1:]], axis=1).astype(np.float32)


def _legend_html(
    scale: tuple[float, float], unit: str, state: State, necrosis: bool, auto: bool,
    side: str | None = None,
) -> str:
    lut = colour_lut()
    stops = ", ".join(
        f"rgb({r},{g},{b}) {100 * i / 10:.0f}%"
        for i, (r, g, b, _) in enumerate(lut[np.linspace(0, 255, 11).astype(int)])
    )
    lo, hi = scale
    quantity = "p" if unit == "MPa" else "p/W<sub>B</sub>"
    ticks = "".join(
        f"<span>{html.escape(_fmt(lo + f * (hi - lo), unit).split()[0])}</span>"
        for f in (0.0, 0.5, 1.0)
    )
    swatch = (
        '<span style="display:inline-block;width:0.9em;height:0.9em;'
        'vertical-align:middle;border:1px solid #666;background:rgb({},{},{})"></span>'
    )
    items = [f"{swatch.format(*ZERO_COLOUR[:3])} no contact stress"]
    if necrosis and state == "necrosis":
        items.append(f"{swatch.format(*CAP_COLOUR[:3])} necrotic cap (unloaded)")
    elif necrosis:
        items.append("dark red circle: border of the necrotic cap (loaded in this view)")
    items.append("black circle: acetabular rim")
    items.append("red ball: stress pole; white ball: peak p<sub>max</sub> (where not at the "
                 "pole)")
    items.append("right-hip convention (side not recorded)" if side is None
                 else f"{side} hip" + (" (mirrored from the model's right-hip convention)"
                                       if side == "left" else ""))
    mode = "automatic (0 … p<sub>max</sub>)" if auto else "fixed"
    return (
        '<div style="font:13px/1.35 system-ui,sans-serif;padding:2px 0">'
        f"<div><b>Contact stress {quantity} [{html.escape(unit)}]</b></div>"
        f'<div style="height:14px;border:1px solid #666;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between">{ticks}</div>'
        f"<div>scale: {mode}</div>"
        f'<div>{"<br>".join(items)}</div>'
        "</div>"
    )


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
