"""The pure stress scene: mesh, colours checked against the stress field, geometry."""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.schemas.inputs import HipInputs
from app.services.compute import compute
from app.viewer.scene import (
    CAP_COLOUR,
    MODEL_TO_WORLD,
    RESOLUTIONS,
    ZERO_COLOUR,
    SceneOptions,
    build_stress_scene,
    colour_lut,
    has_necrosis,
    model_to_world,
    sphere_mesh,
    stress_unit,
)
from hipmodel.geometry import acetabular_frame, anatomical_to_model, unit_from_angles
from tests.app.viewer_support import HIP_A, glb_colours


@pytest.fixture(scope="module")
def hip_a() -> tuple[dict[str, Any], dict[str, Any]]:
    inputs = HipInputs(**HIP_A)
    return inputs.model_dump(), compute(inputs)


@pytest.fixture(scope="module")
def dysplastic() -> tuple[dict[str, Any], dict[str, Any]]:
    """ϑCE = 10°, no weight: the pole lies outside the weight-bearing area."""
    raw = {k: v for k, v in HIP_A.items() if k not in ("necrosis", "weight_kg")}
    inputs = HipInputs(**{**raw, "ce_deg": 10.0})
    return inputs.model_dump(), compute(inputs)


def _world_axis(inputs: dict[str, Any]) -> np.ndarray:
    return model_to_world(acetabular_frame(math.radians(inputs["ce_deg"]))[2])


def test_world_frame_is_a_rotation_with_superior_up() -> None:
    assert_allclose(MODEL_TO_WORLD @ MODEL_TO_WORLD.T, np.eye(3))
    assert np.linalg.det(MODEL_TO_WORLD) == pytest.approx(1.0)
    assert_allclose(model_to_world([-1.0, 0.0, 0.0]), [0, 0, 1])  # up = superior
    assert_allclose(model_to_world([0.0, 0.0, -1.0]), [1, 0, 0])  # lateral
    assert_allclose(model_to_world([0.0, -1.0, 0.0]), [0, 1, 0])  # anterior


@pytest.mark.parametrize("resolution", [RESOLUTIONS[0], 48, RESOLUTIONS[1]])
def test_sphere_is_closed_outward_and_smooth(hip_a: Any, resolution: int) -> None:
    s = build_stress_scene(*hip_a, SceneOptions(resolution=resolution))
    assert s.vertices.dtype == np.float32 and s.faces.dtype == np.uint32
    assert_allclose(np.linalg.norm(s.vertices, axis=1), 1.0, atol=1e-6)
    assert s.faces.max() < len(s.vertices)
    v = s.vertices.astype(float)[s.faces]
    normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    area = np.linalg.norm(normals, axis=1)
    keep = area > 1e-12  # the pole fans have degenerate triangles
    outward = np.einsum("ij,ij->i", normals[keep], v[keep].mean(axis=1))
    assert (outward > 0).all()
    # a polyhedron inscribed in the sphere: area error of order (cell angle)²
    cell = math.pi / 2 / resolution
    assert 0.5 * area.sum() == pytest.approx(4 * np.pi, rel=0.5 * cell**2)
    # cell size 90°/resolution
    assert len(s.vertices) == 2 * (resolution + 1) * 4 * resolution


def test_pole_vertex_has_the_top_colour_and_unloaded_vertices_the_zero_colour(
        hip_a: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results)
    lut = colour_lut()
    nearest = int(np.argmax(s.vertices @ s.pole))
    assert tuple(s.vertex_colours[nearest]) == tuple(lut[-1])
    assert s.stress[nearest] == pytest.approx(results["stress"]["pmax_mpa"], rel=1e-3)

    u = s.vertices.astype(float)
    axis = _world_axis(inputs)
    outside = (u @ axis < -1e-6) | (u @ s.pole < -1e-6)
    assert outside.sum() > len(u) // 3
    assert (s.vertex_colours[outside] == ZERO_COLOUR).all()
    assert (s.stress[outside] == 0).all()
    loaded = s.stress > 0
    # every loaded vertex has a colour of the map, none of them grey
    lut_set = {tuple(c) for c in lut}
    assert all(tuple(c) in lut_set for c in s.vertex_colours[loaded][::37])
    assert not (s.vertex_colours[loaded] == ZERO_COLOUR).all(axis=1).any()


def test_colours_follow_the_cosine_field(hip_a: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results)
    u = s.vertices.astype(float)
    p0 = results["stress"]["p0_mpa"]
    # The rim ring is doubled: its copy on the acetabular side is loaded, the other not.
    _, _, upper = sphere_mesh(48, acetabular_frame(math.radians(inputs["ce_deg"])))
    height = u @ _world_axis(inputs)
    assert (height[upper] > -1e-6).all() and (height[~upper] < 1e-6).all()
    on_wba = upper
    expected = np.where(on_wba, p0 * np.maximum(0.0, u @ s.pole), 0.0)
    assert_allclose(s.stress, expected, atol=1e-6 * p0)
    lut = colour_lut()
    idx = np.rint(np.clip(expected / s.scale[1], 0, 1) * 255).astype(int)
    loaded = expected > 0
    assert (s.vertex_colours[loaded] == lut[idx[loaded]]).all()


def test_necrosis_state_marks_the_cap(hip_a: Any) -> None:
    inputs, results = hip_a
    assert has_necrosis(inputs, results)
    s = build_stress_scene(inputs, results, SceneOptions(state="necrosis"))
    n = inputs["necrosis"]
    centre = model_to_world(anatomical_to_model(unit_from_angles(
        math.radians(n["theta_deg"]), math.radians(n["phi_deg"]))))
    inside = s.vertices.astype(float) @ centre > math.cos(math.radians(n["size_deg"]))
    assert inside.sum() > 50
    assert (s.vertex_colours[inside] == CAP_COLOUR).all()
    assert (s.stress[inside] == 0).all()
    assert s.p_max == pytest.approx(results["necrosis_stress"]["pmax_mpa"])
    assert s.cap_outline is not None
    assert "necrotic cap" in s.legend_html
    # the intact view of the same hip shows stress where the cap is
    intact = build_stress_scene(inputs, results)
    assert (intact.stress[inside] > 0).any()
    assert not (intact.vertex_colours == CAP_COLOUR).all(axis=1).any()


def test_fixed_scale_clips_and_is_named(hip_a: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results, SceneOptions(scale=(0.0, 1.0)))
    lut = colour_lut()
    over = s.stress >= 1.0
    assert over.sum() > 100 and (s.vertex_colours[over] == lut[-1]).all()
    assert "fixed" in s.legend_html and "[MPa]" in s.legend_html
    auto = build_stress_scene(inputs, results)
    assert auto.scale == (0.0, pytest.approx(results["stress"]["pmax_mpa"]))


def test_force_arrow_points_along_R_onto_the_head(hip_a: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results)
    tail, tip = s.force[0].astype(float)
    R = model_to_world(results["force"]["R_components_bw"])
    direction = (tip - tail) / np.linalg.norm(tip - tail)
    assert_allclose(direction, R / np.linalg.norm(R), atol=1e-6)
    assert np.linalg.norm(tip) == pytest.approx(1.02, rel=1e-5)
    assert tip[2] > 0.9  # R presses down on the top of the head
    assert s.force_label == f"R/W_B = {results['force']['R_bw']:.2f}"


def test_rim_lies_on_the_acetabular_great_circle(hip_a: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results)
    pts = s.rim.reshape(-1, 3).astype(float)
    assert_allclose(pts @ _world_axis(inputs), 0.0, atol=1e-5)
    assert {a.name for a in s.axes} == {"superior", "lateral", "anterior"}
    for a in s.axes:  # each label names the model axis it is the negative of
        tip = a.points[0, 1].astype(float)
        axis = "xyz"[int(np.argmax(np.abs(MODEL_TO_WORLD.T @ tip)))]
        assert a.label.endswith(f"(−{axis})")
        assert_allclose(model_to_world(-np.eye(3)["xyz".index(axis)]) * 1.7, tip, atol=1e-6)


def test_units_without_weight_and_pole_outside_the_weight_bearing_area(
        dysplastic: Any) -> None:
    inputs, results = dysplastic
    assert stress_unit(results) == ("m⁻²", 1.0)
    assert not has_necrosis(inputs, results)
    s = build_stress_scene(inputs, results)
    assert not s.pole_in_weight_bearing_area
    assert "outside the weight-bearing area" in s.pole_label
    assert "m⁻²" in s.pole_label and "[m⁻²]" in s.legend_html
    # the vertex nearest the pole is unloaded; the peak sits on the rim
    nearest = int(np.argmax(s.vertices @ s.pole))
    assert tuple(s.vertex_colours[nearest]) == ZERO_COLOUR
    assert s.stress.max() == pytest.approx(results["stress"]["pmax_bw"], rel=1e-4)
    with pytest.raises(ValueError, match="no valid necrosis"):
        build_stress_scene(inputs, results, SceneOptions(state="necrosis"))


@pytest.mark.parametrize("kwargs, match", [
    ({"resolution": 4}, "resolution"),
    ({"resolution": 500}, "resolution"),
    ({"state": "broken"}, "state"),
    ({"scale": (2.0, 1.0)}, "scale"),
])
def test_bad_options_are_refused(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SceneOptions(**kwargs)


def test_glb_round_trips_with_colours_and_a_matte_material(hip_a: Any) -> None:
    import trimesh

    s = build_stress_scene(*hip_a, SceneOptions(resolution=24))
    loaded = trimesh.load(io.BytesIO(s.glb()), file_type="glb", force="mesh", process=False)
    assert len(loaded.vertices) == len(s.vertices)
    assert_allclose(np.asarray(loaded.vertices), s.vertices, atol=1e-6)
    material = loaded.visual.material
    assert getattr(material, "metallicFactor", None) == 0.0
    # the same linear-RGB vertex colours as the trimesh form of the scene
    ref = s.trimesh()
    assert_allclose(np.asarray(ref.vertices), s.vertices, atol=1e-7)
    _, colours = glb_colours(s.glb())
    assert (colours == np.asarray(ref.visual.vertex_colors)).all()


def test_public_surface_is_explicit() -> None:
    import app.api.routes.viewer as routes
    import app.viewer as viewer
    import app.viewer.musculoskeletal as musculoskeletal
    import app.viewer.scene as scene
    import app.viewer.service as service

    for module in (viewer, scene, musculoskeletal, service, routes):
        names = module.__all__
        assert len(names) == len(set(names)), module.__name__
        missing = [n for n in names if not hasattr(module, n)]
        assert not missing, (module.__name__, missing)
    assert callable(viewer.lifespan_hooks)


def test_left_hip_scene_is_mirrored_across_the_sagittal_plane(hip_a: Any) -> None:
    inputs, results = hip_a
    right = build_stress_scene(inputs, results, SceneOptions(state="necrosis"), side="right")
    left = build_stress_scene(inputs, results, SceneOptions(state="necrosis"), side="left")
    unknown = build_stress_scene(inputs, results, SceneOptions(state="necrosis"))
    flip = np.array([-1.0, 1.0, 1.0])
    assert_allclose(left.vertices, right.vertices * flip)
    assert_allclose(unknown.vertices, right.vertices)
    for name in ("pole", "peak"):
        assert_allclose(getattr(left, name), getattr(right, name) * flip, atol=1e-12)
    assert right.pole[0] > 0 > left.pole[0]  # the lateral pole: world +X, mirrored −X
    assert_allclose(left.force, right.force * flip, atol=1e-6)
    assert_allclose(left.rim, right.rim * flip, atol=1e-6)
    assert left.cap_outline is not None and right.cap_outline is not None
    assert_allclose(left.cap_outline, right.cap_outline * flip, atol=1e-6)
    lateral = {a.name: a for a in left.axes}["lateral"]
    assert lateral.points[0, 1, 0] < 0 and lateral.label.startswith("lateral")
    assert (left.stress == right.stress).all()
    assert (left.vertex_colours == right.vertex_colours).all()
    # the mirror reverses the winding: the faces are swapped to stay outward
    v = left.vertices.astype(float)[left.faces]
    normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    keep = np.linalg.norm(normals, axis=1) > 1e-12
    assert (np.einsum("ij,ij->i", normals[keep], v[keep].mean(axis=1)) > 0).all()
    assert "left hip" in left.legend_html and "right hip" in right.legend_html
    assert "side not recorded" in unknown.legend_html
    with pytest.raises(ValueError, match="side"):
        build_stress_scene(inputs, results, side="both")


def test_peak_label_is_not_on_an_unloaded_pole(hip_a: Any, dysplastic: Any) -> None:
    inputs, results = hip_a
    s = build_stress_scene(inputs, results, SceneOptions(state="necrosis"))
    assert results["necrosis_stress"]["pole_in_cap"] and s.peak_where == "cap border"
    # the pole carries no stress (in the cap); the peak is on the cap border, p_max there
    n = inputs["necrosis"]
    centre = model_to_world(anatomical_to_model(unit_from_angles(
        math.radians(n["theta_deg"]), math.radians(n["phi_deg"]))))
    assert float(s.pole @ centre) > math.cos(math.radians(n["size_deg"]))
    assert math.degrees(math.acos(float(s.peak @ centre))) == pytest.approx(n["size_deg"])
    assert s.stress[int(np.argmax(s.vertices @ s.pole))] == 0.0  # the pole is unloaded
    best = int(np.argmax(s.stress))  # the most loaded vertex is next to the peak
    assert math.degrees(math.acos(min(1.0, float(s.vertices[best] @ s.peak)))) < 4.0
    assert "on the border of the necrotic cap" in s.pole_label
    d = build_stress_scene(*dysplastic)
    assert d.peak_where == "rim" and abs(float(d.peak @ _world_axis(dysplastic[0]))) < 1e-9
    assert "on the rim" in d.pole_label
