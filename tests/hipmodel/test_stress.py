"""Cosine contact-stress model (hip-models.md §3) against the published values and its
invariants."""

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from hipmodel import analyse_hip
from hipmodel.geometry import acetabular_frame, rot_y, sphere_grid
from hipmodel.stress import (
    _g,
    acetabular_stress,
    contact_stress,
    contact_stress_frontal,
    frontal_force,
    hemisphere_load,
    measured_force_stress,
    pelvic_to_acetabular,
    pole_angle,
    stress_field,
)
from hipmodel.validation import InputRangeError, ModelDomainError
from tests.hipmodel.conftest import cases

MM, DEG = 1e-3, np.pi / 180


@pytest.mark.parametrize("case", cases("stress"))
def test_published_stress_from_published_force(case):
    # Daniel 2004 Tab. 5.5: from R/W_B = 2.78, ϑR = 7.29° the model gives 3595.6 m⁻², 16.66°.
    s = contact_stress_frontal(case["force_bw"], case["theta_r_deg"] * DEG,
                               case["ce_deg"] * DEG, case["r_mm"] * MM)
    assert_allclose(s.p_max, case["pmax_bw"], rtol=0.005)
    assert abs(np.degrees(s.pole_theta) - case["pole_theta_deg"]) < 0.1
    assert bool(s.pole_in_weight_bearing_area)


@pytest.mark.parametrize("case", cases("chain"))
def test_published_chain_radiograph_to_stress(case):
    a = analyse_hip(*(case[k] * MM for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm")),
                    case["ce_deg"] * DEG)
    assert_allclose(a.stress.p_max, case["pmax_bw"], rtol=0.005)
    assert abs(np.degrees(a.stress.pole_theta) - case["pole_theta_deg"]) < 0.1


def test_pole_equation_root_is_on_the_bracket():
    tr = np.linspace(0.0, np.pi / 2 - 1e-6, 20001)
    ta = pole_angle(tr)
    assert np.all((ta >= tr) & (ta <= tr + np.pi / 2))
    assert np.max(np.abs(_g(ta, tr))) < 1e-12
    # tan form of §3.1 where it is well defined
    mid = (tr > 1e-3) & (tr < 1.5)
    lhs = np.tan(ta[mid] - tr[mid])
    rhs = np.sin(ta[mid]) ** 2 / (np.pi - ta[mid] + np.sin(ta[mid]) * np.cos(ta[mid]))
    assert_allclose(lhs, rhs, rtol=1e-9, atol=1e-12)


def test_pole_angle_outside_domain_is_nan():
    assert np.isnan(pole_angle(np.pi / 2)) and np.isnan(pole_angle(-0.1))
    assert pole_angle(0.0) == 0.0


def test_frontal_relations_of_section_3_2():
    ce, tr = 32 * DEG, 7.29 * DEG
    s = contact_stress_frontal(2.78, tr, ce, 0.0225)
    ac = acetabular_stress(2.78, np.pi / 2 - ce - tr, 0.0, 0.0225)
    assert_allclose(s.theta_a, ac.theta_a, rtol=1e-12)
    assert_allclose(s.pole_theta, ac.theta_a - np.pi / 2 + ce, atol=1e-12)
    assert_allclose(s.p0, ac.p0, rtol=1e-12)
    # §3.3: G_p = −(p0/r) sin(ϑCE − Θ), ϑ_F = 90° + ϑCE − Θ, G_p = (p0/r) cos ϑ_F
    assert_allclose(s.gradient_index, -(s.p0 / 0.0225) * np.sin(ce - s.pole_theta), rtol=1e-12)
    assert_allclose(s.functional_angle, np.pi / 2 + ce - s.pole_theta, rtol=1e-12)
    assert_allclose(s.gradient_index, s.p0 / 0.0225 * np.cos(s.functional_angle), rtol=1e-12)


def _integrate(points, weights, s, ce, r, cap_centre=None, cap_radius=0.0):
    axis = acetabular_frame(ce)[2]
    p = stress_field(points, s.pole, s.p0, axis, cap_centre=cap_centre, cap_radius=cap_radius)
    # The head is pressed by −∫ p n dA: that is the force R on the head.
    return -(p * weights) @ points * r**2


@pytest.fixture(scope="module")
def fine_sphere():
    # A full-sphere grid about an axis unrelated to the acetabulum, so the rim and the
    # cos ν = 0 border cut the cells at random: an independent check of the closed form.
    pts, w = sphere_grid(900, 1800)
    return rot_y(pts @ np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]]), 0.3), w


@pytest.mark.parametrize(("R_bw", "theta_r_deg", "ce_deg", "ry"),
                         [(2.78, 7.29, 32.0, 0.0), (3.2, 12.0, 8.0, 0.0), (2.4, 5.0, 40.0, 0.3),
                          (2.9, -3.0, 25.0, -0.2)])
def test_stress_field_integrates_back_to_R(fine_sphere, R_bw, theta_r_deg, ce_deg, ry):
    R = frontal_force(R_bw, theta_r_deg * DEG) + np.array([0.0, ry, 0.0])
    s = contact_stress(R, ce_deg * DEG, 0.025)
    back = _integrate(*fine_sphere, s, ce_deg * DEG, 0.025)
    assert_allclose(np.linalg.norm(back), np.linalg.norm(R), rtol=1e-3)
    cosang = back @ R / (np.linalg.norm(back) * np.linalg.norm(R))
    assert np.degrees(np.arccos(min(1.0, cosang))) < 0.05


def test_hemisphere_load_matches_quadrature():
    pts, w = sphere_grid(600, 1200, np.pi / 2)
    for th, ph in [(0.2, 0.0), (1.2, 0.7), (1.9, -2.0), (2.6, 3.0)]:
        P = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        num = (np.maximum(0.0, pts @ P) * w) @ pts
        assert_allclose(hemisphere_load(P), num, atol=2e-5)


def test_scalar_and_batched_paths_agree_exactly():
    rng = np.random.default_rng(7)
    n = 500
    R = frontal_force(rng.uniform(2, 4, n), rng.uniform(0, 15, n) * DEG)
    ce = rng.uniform(0, 50, n) * DEG
    r = rng.uniform(0.02, 0.03, n)
    # Some of these hips have ϑCE + ϑR below the limit of the weight-bearing area: they
    # are refused alike (NaN) alone and in the batch.
    batch = contact_stress(R, ce, r, strict=False)
    assert batch.valid.any() and not batch.valid.all()
    for i in range(0, n, 7):
        one = contact_stress(R[i], ce[i], r[i], strict=False)
        for f in ("p0", "p_max", "pole_theta", "pole_phi", "gradient_index",
                  "functional_angle", "valid", "reason"):
            np.testing.assert_array_equal(getattr(one, f), getattr(batch, f)[i], err_msg=f)


@settings(max_examples=50, deadline=None)
@given(R=st.floats(1.5, 5.0), tr=st.floats(-5.0, 20.0), r=st.floats(18.0, 35.0),
       ce=st.floats(0.0, 55.0))
def test_peak_stress_decreases_with_centre_edge_angle(R, tr, r, ce):
    # the load must point into the acetabulum, with a weight-bearing area the model
    # describes (ϑ_F ≥ 10°, reached at ϑCE + ϑR ≈ 3.34°)
    assume(ce + tr > 3.4)
    lo = contact_stress_frontal(R, tr * DEG, ce * DEG, r * MM)
    hi = contact_stress_frontal(R, tr * DEG, (ce + 2.0) * DEG, r * MM)
    assert hi.p_max < lo.p_max


def test_gradient_index_changes_sign_where_pole_crosses_rim():
    ce = np.linspace(-5, 60, 6501) * DEG
    s = contact_stress_frontal(2.348, 9.13 * DEG, ce, 0.025)
    inside = s.pole_in_weight_bearing_area
    assert inside[-1] and not inside[0]
    np.testing.assert_array_equal(s.gradient_index > 0, ~inside)
    k = int(np.flatnonzero(np.diff(inside.astype(int)))[0])
    # At the crossing the pole sits on the rim: Θ = ϑCE, ϑ_F = 90°.
    assert abs(np.degrees(s.pole_theta[k] - ce[k])) < 0.05
    assert abs(np.degrees(s.functional_angle[k]) - 90) < 0.05
    # Continuity of the peak across the crossing: the rim formula meets p0.
    assert_allclose(s.p_max[k], s.p_max[k + 1], rtol=1e-3)


def test_force_beyond_rim_is_a_domain_error():
    # ϑCE + ϑR ≤ 0: the load points at or past the lateral rim.
    with pytest.raises(ModelDomainError, match="beyond the acetabular rim") as info:
        contact_stress_frontal(2.5, 10 * DEG, -15 * DEG, 0.025)
    assert info.value.reason == "force_outside_acetabulum"
    s = contact_stress_frontal(2.5, 10 * DEG, np.array([-15.0, 20.0]) * DEG, 0.025, strict=False)
    assert s.valid.tolist() == [False, True] and np.isnan(s.p_max[0])


def test_stress_inputs_are_range_checked():
    with pytest.raises(InputRangeError, match=r"r_mm .*15 and 40 mm; 2\.25 mm"):
        contact_stress_frontal(2.78, 0.1, 0.5, 0.00225)
    with pytest.raises(InputRangeError, match=r"ce_deg .*-30 and 70 deg"):
        contact_stress_frontal(2.78, 0.1, 80 * DEG, 0.0225)


def test_mirror_symmetry_anterior_posterior():
    # A posterior force component mirrored to anterior mirrors the pole, same peak.
    a = contact_stress(np.array([2.7, 0.3, -0.35]), 30 * DEG, 0.025)
    b = contact_stress(np.array([2.7, -0.3, -0.35]), 30 * DEG, 0.025)
    assert_allclose(a.p_max, b.p_max, rtol=1e-12)
    assert_allclose(a.pole * [1, -1, 1], b.pole, atol=1e-12)


def test_measured_force_transform_is_a_rotation_and_dysplasia_loads_the_rim(orthoload):
    F = np.array([f for f in orthoload.values()])
    for beta in (49.4, 10.0):
        Fa = pelvic_to_acetabular(F, beta * DEG, 70.3 * DEG)
        assert_allclose(np.linalg.norm(Fa, axis=1), np.linalg.norm(F, axis=1), rtol=1e-12)
    normal = measured_force_stress(F, 49.4 * DEG, 70.3 * DEG, 0.027)
    dysplastic = measured_force_stress(F, 10.0 * DEG, 70.3 * DEG, 0.027)
    assert np.all(np.isfinite(normal.p_max)) and np.all(np.isfinite(dysplastic.p_max))
    assert np.all(dysplastic.p_max > 2 * normal.p_max)


def test_general_and_frontal_paths_agree():
    rng = np.random.default_rng(3)
    R_bw, tr = rng.uniform(2, 4, 300), rng.uniform(-5, 15, 300) * DEG
    ce = rng.uniform(0, 60, 300) * DEG
    ce = np.where(ce + tr > 0.02, ce, 0.3)
    # Hips below the limit of the weight-bearing area are refused by both, for one reason.
    fast = contact_stress_frontal(R_bw, tr, ce, 0.025, strict=False)
    general = contact_stress(frontal_force(R_bw, tr), ce, 0.025, strict=False)
    assert fast.valid.sum() > 250 and not fast.valid.all()
    np.testing.assert_array_equal(fast.valid, general.valid)
    np.testing.assert_array_equal(fast.reason, general.reason)
    for f in ("p0", "p_max", "pole_theta", "theta_a", "gradient_index", "functional_angle"):
        assert_allclose(getattr(fast, f), getattr(general, f), rtol=1e-11, atol=1e-11)
    assert_allclose(fast.pole, general.pole, atol=1e-12)
