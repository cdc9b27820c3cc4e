"""The pure musculoskeletal scene: bones registered to the model frame and scaled to the
patient, muscle tubes (diameter ∝ PCSA, colour ∝ force), R, mirroring, attribution."""

from __future__ import annotations

import fnmatch
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.schemas.inputs import HipInputs
from app.viewer.musculoskeletal import (
    BONE_CREDIT,
    IDLE_MUSCLE_COLOUR,
    MESH_DIR,
    MUSCLE_COLOUR_MAP,
    TUBE_DIAMETER_MAX,
    TUBE_DIAMETER_MIN,
    bone_meshes,
    build_muscle_scene,
    surface_distance,
    tube_mesh,
)
from app.viewer.scene import colour_lut, model_to_world
from hipmodel.geometry import rot_y
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M
from hipmodel.optimisation import PatientGeometry, equilibrium_problem, optimise
from hipmodel.optimisation.problem import LEG_OFFSET_FRACTION, PELVIC_ROTATION_RAD
from tests.app.viewer_support import HIP_A

ROOT = Path(__file__).resolve().parents[2]
MM = 1e-3


@pytest.fixture(scope="module")
def inputs() -> dict[str, Any]:
    return HipInputs(**HIP_A).model_dump()


def _geometry(inputs: dict[str, Any]) -> PatientGeometry:
    return PatientGeometry(*(inputs[k] * MM for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")))


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    t = v.astype(float)[f]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


def test_bones_sit_on_the_head_centre_of_the_model_frame() -> None:
    bones = bone_meshes()  # the reference pelvis: no scaling
    femur, _ = bones["femur"]
    pelvis, _ = bones["pelvis"]
    # the femoral head is a sphere about the origin (gait2392's head radius ≈ 23 mm)
    near = np.linalg.norm(femur, axis=1)
    head = near[near < 0.03]
    assert len(head) > 20 and 0.019 < head.min() and np.median(head) == pytest.approx(
        0.0234, abs=0.001)
    # the acetabulum surrounds it: no pelvis vertex inside the head, the nearest ones on it
    assert 0.022 < np.linalg.norm(pelvis, axis=1).min() < 0.028
    # model frame: the pelvis is above (x < 0) and medial (z > 0) of the head, the femur
    # below it down to the knee (about the femur length x0 = 42.3 cm)
    assert pelvis[:, 0].min() < -0.15 and pelvis[:, 2].max() > 0.2
    assert femur[:, 0].max() == pytest.approx(FEMUR_LENGTH_M, abs=0.01)
    # the pelvis is symmetric about the midline z = 8.35 cm (the other hip centre), so its
    # z extent is centred there (up to the −0.5° pelvic rotation)
    assert (pelvis[:, 2].min() + pelvis[:, 2].max()) / 2 == pytest.approx(0.0835, abs=0.002)


def test_bones_follow_the_patient_scaling_of_the_attachment_points(
        inputs: dict[str, Any]) -> None:
    g = _geometry(inputs)
    ref, patient = bone_meshes(), bone_meshes(g)
    r = REFERENCE_PELVIS_M
    # pelvis: x by H/H_ref, z by C/C_ref, y unchanged, before the same −0.5° rotation
    p0 = rot_y(ref["pelvis"][0], -PELVIC_ROTATION_RAD)
    p1 = rot_y(patient["pelvis"][0], -PELVIC_ROTATION_RAD)
    assert_allclose(p1, p0 * np.array([g.pelvic_height / r["H"], 1, g.pelvic_width / r["C"]]),
                    atol=1e-12)
    # femur: the trochanteric rule near the head, unscaled at the knee, rotated by ϑ(l)
    theta = [math.asin(LEG_OFFSET_FRACTION * length / FEMUR_LENGTH_M)
             for length in (r["l"], g.interhip_distance)]
    f0 = rot_y(ref["femur"][0], theta[0])
    f1 = rot_y(patient["femur"][0], theta[1])
    proximal = f0[:, 0] <= 0.10
    sx, sz = g.trochanter_x / r["x"], g.trochanter_z / r["z"]
    assert_allclose(f1[proximal], f0[proximal] * np.array([sx, 1, sz]), atol=1e-12)
    knee = f0[:, 0] > 0.3
    assert knee.sum() > 50
    assert_allclose(f1[knee], f0[knee], atol=1e-12)
    # l turns the femur: the knee moves medially by the angle ϑ = arcsin(0.24 l/x0)
    knee_ref, knee_pat = ref["femur"][0][knee].mean(0), patient["femur"][0][knee].mean(0)
    angle = math.atan2(knee_pat[2], knee_pat[0]) - math.atan2(knee_ref[2], knee_ref[0])
    assert angle == pytest.approx(theta[1] - theta[0], abs=1e-9)
    assert theta[1] - theta[0] > math.radians(0.8)  # hip A's l = 19.9 cm > 16.9 cm
    # the femur stays one non-inverted surface (the blend is monotonic)
    assert _signed_volume(*patient["femur"]) > 0


@pytest.mark.parametrize("x_mm", [60.0, 1.0, -40.0])
def test_femur_mesh_stays_whole_at_the_ends_of_the_trochanter_range(
        inputs: dict[str, Any], x_mm: float) -> None:
    g = _geometry({**inputs, "x_mm": x_mm})
    femur, faces = bone_meshes(g)["femur"]
    assert np.isfinite(femur).all() and _signed_volume(femur, faces) > 0


@pytest.mark.parametrize(("model", "pelvic_mm", "femoral_mm"), [("9", 20.0, 20.0),
                                                                ("27", 25.0, 5.0)])
def test_attachment_points_lie_near_the_bones(inputs: dict[str, Any], model: str,
                                              pelvic_mm: float, femoral_mm: float) -> None:
    """Registration quality: median distance of the points to the bone surface."""
    g = _geometry(inputs)
    bones = bone_meshes(g)
    problem = equilibrium_problem(model, geometry=g)
    pelvic = surface_distance(problem.pelvic, *bones["pelvis"]) / MM
    # the knee muscles insert on the tibia (below the femur mesh)
    on_femur = problem.femoral[:, 0] < 0.35
    femoral = surface_distance(problem.femoral[on_femur], *bones["femur"]) / MM
    assert np.median(pelvic) < pelvic_mm
    assert np.median(femoral) < femoral_mm


@pytest.mark.parametrize("model", ["9", "27"])
def test_muscle_scene_tubes_follow_pcsa_and_colour_the_force(inputs: dict[str, Any],
                                                             model: str) -> None:
    m = build_muscle_scene(inputs, model=model, criterion="F3")
    g = _geometry(inputs)
    wb = inputs["weight_kg"] * 9.81
    problem = equilibrium_problem(model, geometry=g, body_weight=wb)
    result = optimise(problem, "F3")
    assert m.names == tuple(problem.muscles.names)
    pcsa = problem.muscles.pcsa
    assert_allclose(m.widths, np.maximum(TUBE_DIAMETER_MAX * pcsa / pcsa.max(),
                                         TUBE_DIAMETER_MIN))
    assert m.widths[np.argmax(pcsa)] == pytest.approx(0.4)
    r = inputs["r_mm"] * MM
    assert_allclose(m.segments[:, 0], model_to_world(problem.pelvic) / r, rtol=1e-6)
    assert_allclose(m.segments[:, 1], model_to_world(problem.femoral) / r, rtol=1e-6)
    # each tube: a closed cylinder of that diameter about the muscle's line of action
    for (v, f), seg, width in zip(m.tubes, m.segments.astype(float), m.widths, strict=True):
        axis = (seg[1] - seg[0]) / np.linalg.norm(seg[1] - seg[0])
        rel = v.astype(float) - seg[0]
        radial = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
        assert_allclose(radial[:-2], width / 2, atol=1e-4)  # float32 at ~20 r
        assert_allclose(v[-2:], seg, atol=1e-5)
        assert _signed_volume(v, f) > 0
    assert_allclose(m.forces_bw, result.forces / wb, rtol=1e-9, atol=1e-12)
    lut = colour_lut(MUSCLE_COLOUR_MAP)
    assert tuple(m.colours[int(np.argmax(m.forces_bw))]) == tuple(lut[-1, :3])
    assert (m.colours[result.forces < 1e-3] == IDLE_MUSCLE_COLOUR).all()
    assert m.R_bw == pytest.approx(result.R_bw_magnitude)
    # the arrow points along R and ends on the head surface
    d = (m.force[0, 1] - m.force[0, 0]).astype(float)
    assert_allclose(d / np.linalg.norm(d), model_to_world(result.R_bw) / result.R_bw_magnitude,
                    atol=1e-6)
    assert float(np.linalg.norm(m.force[0, 1])) == pytest.approx(1.02, abs=1e-5)
    # the bones, in units of r, as bone_meshes places them
    bones = bone_meshes(g)
    assert [b.name for b in m.bones] == ["pelvis", "femur"]
    for b in m.bones:
        assert_allclose(b.vertices, model_to_world(bones[b.name][0]) / r, rtol=1e-5, atol=1e-6)
    assert "CC BY 3.0" in m.legend_html and "Delp" in m.legend_html
    assert "PCSA" in m.legend_html


def test_left_hip_musculoskeletal_scene_is_mirrored(inputs: dict[str, Any]) -> None:
    right = build_muscle_scene(inputs, model="27", criterion="F3", side="right")
    left = build_muscle_scene(inputs, model="27", criterion="F3", side="left")
    flip = np.array([-1.0, 1.0, 1.0])
    assert_allclose(left.segments, right.segments * flip)
    assert_allclose(left.force, right.force * flip, atol=1e-6)
    for lb, rb in zip(left.bones, right.bones, strict=True):
        assert_allclose(lb.vertices, rb.vertices * flip)
        # mirrored triangles are swapped to stay outward
        assert _signed_volume(lb.vertices, lb.faces) == pytest.approx(
            _signed_volume(rb.vertices, rb.faces), rel=1e-5)
    assert all(_signed_volume(v, f) > 0 for v, f in left.tubes)
    # lateral is +X for a right hip, −X for a left one: the greater trochanter side
    assert right.bones[1].vertices[:, 0].max() > 1.0 > -1.0 > left.bones[1].vertices[:, 0].min()
    assert "left hip" in left.legend_html and "right hip" in right.legend_html
    with pytest.raises(ValueError, match="side"):
        build_muscle_scene(inputs, side="both")


def test_muscle_scene_refuses_an_unknown_criterion(inputs: dict[str, Any]) -> None:
    with pytest.raises(KeyError, match="F3"):
        build_muscle_scene(inputs, criterion="no-such-criterion")


def test_tube_mesh_is_a_closed_cylinder() -> None:
    v, f = tube_mesh(np.zeros(3), np.array([0.0, 0.0, 2.0]), 0.5, sections=16)
    assert v.shape == (34, 3) and f.shape == (64, 3)
    # volume of the inscribed 16-gon prism
    assert _signed_volume(v, f) == pytest.approx(2.0 * 8 * 0.25 * math.sin(2 * math.pi / 16))


def test_meshes_are_shipped_with_their_licence_and_packaged() -> None:
    assert BONE_CREDIT.startswith("Bones: Delp")
    files = sorted(p.name for p in MESH_DIR.iterdir())
    assert files == ["ATTRIBUTION.md", "femur_r.obj", "pelvis.obj"]
    attribution = (MESH_DIR / "ATTRIBUTION.md").read_text(encoding="utf-8")
    for needed in ("CC BY 3.0", "creativecommons.org/licenses/by/3.0", "Delp S.L.",
                   "gait2392", "Changes made by HIPSTRESS"):
        assert needed in attribution
    for obj in ("pelvis.obj", "femur_r.obj"):
        assert "CC BY 3.0" in (MESH_DIR / obj).read_text(encoding="ascii").splitlines()[0]
    # the wheel carries them (setuptools package data of app.viewer) ...
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = config["tool"]["setuptools"]["package-data"]["app.viewer"]
    for name in files:
        assert any(fnmatch.fnmatch(f"meshes/{name}", p) for p in patterns), name
    # ... and the image: the Dockerfile copies app/, which .dockerignore leaves alone
    assert "COPY app ./app" in (ROOT / "Dockerfile").read_text(encoding="utf-8")
    ignored = [line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()
               if line.strip() and not line.startswith(("#", "!"))]
    for name in files:
        path = f"app/viewer/meshes/{name}"
        assert not any(fnmatch.fnmatch(path, p) or path.startswith(p.rstrip("/*") + "/")
                       for p in ignored), path
