"""Pure description of the musculoskeletal scene: bones, muscle tubes and the force R.

The second scene kind of the viewer (the old OpenDX view of the dissertation): the
pelvis and femur of the Delp et al. (1990) lower-limb model (OpenSim gait2392, CC BY
3.0, ``meshes/ATTRIBUTION.md``), registered to the model frame and scaled to the
patient's pelvis; the muscles of the 9- or 27-muscle model as tubes between their
attachment points, diameter ∝ PCSA, colour ∝ the force of one static optimisation
criterion (:mod:`hipmodel.optimisation`); and the hip joint resultant force R of that
criterion as an arrow onto the femoral head.

Frames and units are those of :mod:`app.viewer.scene` (world X lateral, Y anterior,
Z superior; lengths in units of the head radius r; a left hip mirrored X → −X).

Registration (docs/viewer.md). The meshes come in the gait2392 URDF frame (x anterior,
y left, z up), the femur with its origin at the head centre, the pelvis with the right
hip joint centre at (−0.0707, −0.0835, −0.0661) m. Both are turned into the model frame
(x down, y posterior, z medial of a right hip), the pelvis shifted so that its hip
centre is the model origin, and then deformed exactly as
:func:`hipmodel.optimisation.equilibrium_problem` moves the attachment points: pelvis
``x *= H/H_ref, z *= C/C_ref`` then ``rot_y(−0.5°)``; femur (proximal 10 cm)
``x *= x/x_ref, z *= z/z_ref``, blended back to unscaled below, then ``rot_y(−ϑ)``,
ϑ = arcsin(0.24 l / x0). So every attachment point keeps its place on the bone whatever
the patient's l, C, H, z and x.
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.viewer.scene import colour_lut, model_to_world

__all__ = [
    "ARROW_R_PER_BW",
    "BONE_COLOUR",
    "BONE_CREDIT",
    "BONES",
    "GAIT2392_HIP_R",
    "IDLE_MUSCLE_COLOUR",
    "MESH_DIR",
    "MUSCLE_COLOUR_MAP",
    "R_COLOUR",
    "TUBE_DIAMETER_MAX",
    "URDF_TO_MODEL",
    "Bone",
    "MuscleScene",
    "bone_meshes",
    "build_muscle_scene",
    "surface_distance",
    "tube_mesh",
]

#: Colour map of the muscle forces (distinct from the stress map on purpose).
MUSCLE_COLOUR_MAP = "plasma"
#: RGB of muscles that carry no force at the optimum.
IDLE_MUSCLE_COLOUR = (150, 150, 150)
#: RGB of the bones (ivory; neither in the force map nor the arrow's orange).
BONE_COLOUR = (226, 216, 190)
#: RGB of the arrow of R (green: a hue the force map plasma never takes).
R_COLOUR = (20, 165, 70)
#: Length of the arrow of R per body weight [units of r per W_B].
ARROW_R_PER_BW = 1.2
#: Folder of the shipped bone meshes (OBJ, metres) and their licence.
MESH_DIR = Path(__file__).with_name("meshes")
#: Bone id → (mesh file, label, default opacity).
BONES: dict[str, tuple[str, str, float]] = {
    "pelvis": ("pelvis.obj", "Pelvis", 0.55),
    "femur": ("femur_r.obj", "Femur", 0.85),
}
#: Credit line the viewer shows with the bones (CC BY 3.0 asks for it).
BONE_CREDIT = ("Bones: Delp et al. 1990 lower-limb model (OpenSim gait2392: Delp, Loan, "
               "Hoy, Zajac, Topp, Rosen, Thelen, Anderson, Seth), CC BY 3.0; "
               "rotated, placed and scaled to this pelvis")
#: Right hip joint centre of gait2392 in its pelvis frame (URDF joint_femur_r) [m].
GAIT2392_HIP_R = np.array([-0.0707, -0.0835, -0.0661])
#: Rows: model x (down), y (posterior), z (medial) in URDF coordinates (x anterior,
#: y left, z up); z medial is +y for the right hip the meshes are.
URDF_TO_MODEL = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: Diameter of the tube of the largest PCSA [units of r]; the others ∝ PCSA.
TUBE_DIAMETER_MAX = 0.4
#: Thinnest tube drawn, so that small muscles stay visible [units of r].
TUBE_DIAMETER_MIN = 0.04
_GRAVITY = 9.81  # [m/s²], as the analysis service converts kg to N
_IDLE_N = 1e-3  # a muscle below this force is drawn as idle [N]
# Proximal femur scaled like the trochanteric points (|x| < 10 cm in equilibrium_problem),
# blended back to unscaled over the next 5 cm (so the mesh stays in one piece).
_TROCHANTERIC_LIMIT = 0.10
_BLEND = 0.05
# The mesh cannot follow a trochanter scaled through zero or flipped (x ≤ 0): it keeps
# at least this fraction of its height.
_MIN_TROCHANTER_SCALE = 0.25
_TUBE_SECTIONS = 12


@lru_cache(maxsize=len(BONES))
def _obj(filename: str) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices [m] and triangles (0-based) of a shipped OBJ file (``v`` and ``f`` only)."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    for line in (MESH_DIR / filename).read_text(encoding="ascii").splitlines():
        if line.startswith("v "):
            vertices.append([float(t) for t in line.split()[1:4]])
        elif line.startswith("f "):
            faces.append([int(t.split("/")[0]) - 1 for t in line.split()[1:4]])
    v, f = np.array(vertices), np.array(faces, dtype=np.int64)
    v.flags.writeable = False
    f.flags.writeable = False
    return v, f


def bone_meshes(geometry: Any = None) -> dict[str, tuple[NDArray[np.float64],
                                                         NDArray[np.int64]]]:
    """Pelvis and femur registered to the model frame and scaled to one patient.

    Parameters
    ----------
    geometry : hipmodel.optimisation.PatientGeometry, optional
        The patient's l, C, H, z, x [m]; None is the reference pelvis (ratios 1,
        l = 16.9 cm).

    Returns
    -------
    dict
        ``{"pelvis": (vertices, faces), "femur": (vertices, faces)}``, vertices in the
        model frame (origin the head centre, x down, y posterior, z medial) [m].

    Notes
    -----
    The same scaling and rotations as the attachment points of
    :func:`hipmodel.optimisation.equilibrium_problem` (§2 step 1 and §6): pelvis
    ``x *= H/H_ref``, ``z *= C/C_ref``, ``rot_y(−0.5°)``; femur vertices above
    x = 10 cm ``x *= x/x_ref``, ``z *= z/z_ref`` (the trochanteric rule), the factors
    going linearly back to 1 below (knee unscaled), then ``rot_y(−arcsin(0.24 l/x0))``.
    y is never scaled, as for the points.
    """
    from hipmodel.geometry import rot_y
    from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M
    from hipmodel.optimisation import PatientGeometry
    from hipmodel.optimisation.problem import LEG_OFFSET_FRACTION, PELVIC_ROTATION_RAD

    geo = geometry or PatientGeometry.reference()
    ref = REFERENCE_PELVIS_M
    length_l, width_c, height_h, troch_z, troch_x = geo.values()

    pv, pf = _obj(BONES["pelvis"][0])
    pelvis = (pv - GAIT2392_HIP_R) @ URDF_TO_MODEL.T
    pelvis[:, 0] *= height_h / ref["H"]
    pelvis[:, 2] *= width_c / ref["C"]
    pelvis = rot_y(pelvis, PELVIC_ROTATION_RAD)

    fv, ff = _obj(BONES["femur"][0])
    femur = fv @ URDF_TO_MODEL.T
    sx = max(troch_x / ref["x"], _MIN_TROCHANTER_SCALE)
    sz = troch_z / ref["z"]
    x = femur[:, 0].copy()
    # Full trochanteric scaling down to the limit, then x mapped linearly from
    # (limit, sx·limit) to (end, end) and left alone below; `end` keeps the map monotonic.
    end = _TROCHANTERIC_LIMIT * max(sx, 1.0) + _BLEND
    w = np.clip((end - x) / (end - _TROCHANTERIC_LIMIT), 0.0, 1.0)  # 1 proximal, 0 distal
    femur[:, 0] = np.where(
        x <= _TROCHANTERIC_LIMIT, x * sx,
        np.where(x >= end, x, sx * _TROCHANTERIC_LIMIT
                 + (x - _TROCHANTERIC_LIMIT) * (end - sx * _TROCHANTERIC_LIMIT)
                 / (end - _TROCHANTERIC_LIMIT)))
    femur[:, 2] *= w * sz + (1.0 - w)
    theta = math.asin(LEG_OFFSET_FRACTION * length_l / FEMUR_LENGTH_M)
    femur = rot_y(femur, -theta)
    return {"pelvis": (pelvis, np.asarray(pf)), "femur": (femur, np.asarray(ff))}


def tube_mesh(p0: NDArray[np.float64], p1: NDArray[np.float64], radius: float,
              sections: int = _TUBE_SECTIONS) -> tuple[NDArray[np.float32], NDArray[np.uint32]]:
    """Closed cylinder from ``p0`` to ``p1`` (a straight-line muscle).

    Returns vertices (2·sections + 2, 3) and outward triangles (4·sections, 3).
    """
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    axis = p1 - p0
    axis /= max(float(np.linalg.norm(axis)), 1e-12)
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    phi = np.arange(sections) * (2.0 * math.pi / sections)
    ring = radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    vertices = np.concatenate([p0 + ring, p1 + ring, [p0, p1]])
    i = np.arange(sections)
    j = (i + 1) % sections
    n = sections
    # (e1, e2, axis) is right-handed: counter-clockwise seen from outside
    side = np.concatenate([np.stack([i, j, n + j], 1), np.stack([i, n + j, n + i], 1)])
    caps = np.concatenate([np.stack([np.full(n, 2 * n), j, i], 1),
                           np.stack([np.full(n, 2 * n + 1), n + i, n + j], 1)])
    return vertices.astype(np.float32), np.concatenate([side, caps]).astype(np.uint32)


def surface_distance(points: NDArray[np.float64], vertices: NDArray[np.float64],
                     faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """Distance of each point to the nearest point of a triangle mesh (same unit)."""
    import trimesh

    triangles = np.asarray(vertices, dtype=float)[np.asarray(faces)]
    out = np.empty(len(points))
    for k, p in enumerate(np.asarray(points, dtype=float)):
        nearest = trimesh.triangles.closest_point(triangles, np.repeat(p[None], len(triangles), 0))
        out[k] = float(np.min(np.linalg.norm(nearest - p, axis=1)))
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class Bone:
    """One bone mesh of the scene (world frame, units of r).

    Attributes
    ----------
    name : {"pelvis", "femur"}
        Id (scene node ``/muscles/<name>``).
    label : str
        Name in the controls.
    vertices : ndarray (n, 3) float32
    faces : ndarray (m, 3) uint32
        Outward triangles (swapped for a mirrored left hip).
    opacity : float
        Opacity the view opens with [0, 1].
    """

    name: str
    label: str
    vertices: NDArray[np.float32]
    faces: NDArray[np.uint32]
    opacity: float


@dataclasses.dataclass(frozen=True, eq=False)
class MuscleScene:
    """Bones and muscles of one model under one optimisation criterion (world frame,
    units of r).

    Attributes
    ----------
    model : str
        Muscle model, ``"9"`` or ``"27"``.
    criterion, criterion_label : str
        Criterion id of :data:`hipmodel.optimisation.CRITERIA` and its formula.
    names : tuple of str
        Muscle names.
    segments : ndarray (n, 2, 3) float32
        Pelvic and femoral attachment point of every muscle.
    widths : ndarray (n,)
        Tube diameter ∝ PCSA (at least ``TUBE_DIAMETER_MIN``) [units of r].
    tubes : tuple of (vertices, faces)
        The closed cylinder of every muscle.
    forces_bw : ndarray (n,)
        Muscle forces F_i/W_B [1].
    colours : ndarray (n, 3) uint8
        sRGB colour of each muscle (force scale 0 … max F_i).
    bones : tuple of Bone
        Pelvis and femur, registered and scaled to the patient.
    force : ndarray (1, 2, 3) float32
        Arrow of the hip joint resultant force R on the head (ends on the surface).
    R_bw : float
        |R|/W_B [1].
    body_weight_n : float
        W_B used [N] (the patient's, else the published scripts' 800 N).
    side : {"left", "right"} or None
        The patient's hip (a left hip is mirrored).
    camera_position, camera_look_at : ndarray (3,)
        Frontal view from anterior.
    legend_html : str
        Force colour bar, width key, criterion, R and the bones' credit.
    """

    model: str
    criterion: str
    criterion_label: str
    names: tuple[str, ...]
    segments: NDArray[np.float32]
    widths: NDArray[np.float64]
    tubes: tuple[tuple[NDArray[np.float32], NDArray[np.uint32]], ...]
    forces_bw: NDArray[np.float64]
    colours: NDArray[np.uint8]
    bones: tuple[Bone, ...]
    force: NDArray[np.float32]
    R_bw: float
    body_weight_n: float
    side: str | None
    camera_position: NDArray[np.float64]
    camera_look_at: NDArray[np.float64]
    legend_html: str


def build_muscle_scene(
    inputs: Mapping[str, Any], *, model: str = "9", criterion: str = "F3",
    side: str | None = None,
) -> MuscleScene:
    """Solve the static optimisation for the analysed pelvis and describe its bones and
    muscles.

    Parameters
    ----------
    inputs : mapping
        Stored inputs: ``l_mm, c_mm, h_mm, z_mm, x_mm, r_mm`` [mm], optional
        ``weight_kg`` [kg].
    model : {"9", "27"}
        Muscle model of :func:`hipmodel.muscles.get_muscle_set`.
    criterion : str
        Criterion id of :data:`hipmodel.optimisation.CRITERIA`.
    side : {"left", "right"} or None, optional
        The patient's hip; a left hip is mirrored across the sagittal plane.

    Returns
    -------
    MuscleScene

    Raises
    ------
    KeyError
        For an unknown criterion (the message lists the valid ones).
    ValueError
        For a side other than left, right or None.
    hipmodel.ModelDomainError
        When the optimisation has no solution for this pelvis.
    """
    from hipmodel.optimisation import (
        BODY_WEIGHT_N,
        PatientGeometry,
        equilibrium_problem,
        get_criterion,
        optimise,
    )

    if side not in (None, "left", "right"):
        raise ValueError(f"side must be 'left', 'right' or None, {side!r} was given")
    crit = get_criterion(criterion)
    mm = 1e-3
    geometry = PatientGeometry(
        float(inputs["l_mm"]) * mm, float(inputs["c_mm"]) * mm, float(inputs["h_mm"]) * mm,
        float(inputs["z_mm"]) * mm, float(inputs["x_mm"]) * mm)
    weight = inputs.get("weight_kg")
    body_weight = float(weight) * _GRAVITY if weight else BODY_WEIGHT_N
    problem = equilibrium_problem(model, geometry=geometry, body_weight=body_weight)
    result = optimise(problem, criterion)

    r = float(inputs["r_mm"]) * mm
    # a left hip is seen mirrored (world X → −X), as in the stress scene
    flip = np.array([-1.0, 1.0, 1.0]) if side == "left" else np.ones(3)
    pelvic = model_to_world(problem.pelvic) / r * flip
    femoral = model_to_world(problem.femoral) / r * flip
    segments = np.stack([pelvic, femoral], axis=1).astype(np.float32)
    pcsa = np.asarray(problem.muscles.pcsa, dtype=float)
    widths = np.maximum(TUBE_DIAMETER_MAX * pcsa / pcsa.max(), TUBE_DIAMETER_MIN)
    tubes = tuple(tube_mesh(pelvic[i], femoral[i], widths[i] / 2) for i in range(len(pcsa)))
    forces = np.asarray(result.forces, dtype=float)
    lut = colour_lut(MUSCLE_COLOUR_MAP)
    top = float(forces.max()) if forces.max() > 0 else 1.0
    colours = lut[np.rint(np.clip(forces / top, 0, 1) * 255).astype(np.intp), :3].copy()
    colours[forces < _IDLE_N] = IDLE_MUSCLE_COLOUR

    bones = []
    for name, (vertices, faces) in bone_meshes(geometry).items():
        v = model_to_world(vertices) / r * flip
        f = faces[:, [0, 2, 1]] if side == "left" else faces
        bones.append(Bone(name, BONES[name][1], v.astype(np.float32), f.astype(np.uint32),
                          BONES[name][2]))

    R = model_to_world(result.R_bw) * flip
    R_bw = float(np.linalg.norm(R))
    R_hat = R / R_bw
    tip = -R_hat * 1.02
    force = np.array([[tip - R_hat * ARROW_R_PER_BW * R_bw, tip]], dtype=np.float32)

    # Frame the hip: look at a point below the head centre, far enough to see the whole
    # pelvis and the proximal femur (from anterior, slightly above).
    pts = bones[0].vertices.astype(float)
    extent = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
    # between the head and the pelvic midline (world X of the other hip is −2·(−X) mean)
    midline = 0.5 * (pts[:, 0].min() + pts[:, 0].max())
    centre = np.array([0.4 * midline, 0.0, -0.15 * extent])
    camera_position = centre + np.array([0.0, 2.7 * extent, 0.2 * extent])

    stops = ", ".join(
        f"rgb({c[0]},{c[1]},{c[2]}) {100 * i / 10:.0f}%"
        for i, c in enumerate(lut[np.linspace(0, 255, 11).astype(int)]))
    top_bw = top / body_weight
    widest_mm = TUBE_DIAMETER_MAX * r / mm
    side_text = ("left hip (mirrored from the model's right-hip convention)" if side == "left"
                 else "right hip" if side else "right-hip convention (side not recorded)")
    legend = (
        '<div style="font:13px/1.35 system-ui,sans-serif">'
        f"<div><b>Muscle force F/W<sub>B</sub></b> ({html.escape(model)} muscles, "
        f"criterion {html.escape(crit.formula)})</div>"
        f'<div style="height:14px;border:1px solid #666;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between"><span>0</span>'
        f"<span>{top_bw / 2:.2f}</span><span>{top_bw:.2f}</span></div>"
        f"<div>tube diameter ∝ physiological cross-section (PCSA): {widest_mm:.1f} mm for "
        f"{pcsa.max() * 1e4:.1f} cm² (at least {TUBE_DIAMETER_MIN * r / mm:.1f} mm); "
        "grey: no force</div>"
        f"<div>R/W<sub>B</sub> = {R_bw:.2f}, W<sub>B</sub> = {body_weight:.0f} N"
        f'{"" if weight else " (default of the published model)"}; green arrow: R on '
        "the femoral head</div>"
        f"<div>{side_text}</div>"
        f'<div style="color:#555;font-size:11px">{html.escape(BONE_CREDIT)}</div>'
        "</div>"
    )
    return MuscleScene(
        model=str(model), criterion=criterion, criterion_label=crit.formula,
        names=tuple(problem.muscles.names), segments=segments, widths=widths, tubes=tubes,
        forces_bw=forces / body_weight, colours=colours, bones=tuple(bones), force=force,
        R_bw=R_bw, body_weight_n=body_weight, side=side, camera_position=camera_position,
        camera_look_at=centre, legend_html=legend,
    )
