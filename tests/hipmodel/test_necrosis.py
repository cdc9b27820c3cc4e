"""Necrosis model (hip-models.md §4): closed form against the published values and
against direct quadrature over the sphere."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hipmodel import NecroticCap, analyse_hip
from hipmodel.geometry import acetabular_frame, sphere_grid
from hipmodel.necrosis import cap_direction, cap_load, necrosis_stress, necrosis_stress_numerical
from hipmodel.stress import contact_stress, frontal_force, stress_field
from hipmodel.validation import InputRangeError, ModelDomainError
from tests.hipmodel.conftest import cases

MM, DEG = 1e-3, np.pi / 180


def _args(case):
    R = frontal_force(case["force_bw"], case["theta_r_deg"] * DEG)
    return (R, case["ce_deg"] * DEG, case["r_mm"] * MM, case["theta_n_deg"] * DEG,
            case["phi_n_deg"] * DEG, case["size_deg"] * DEG)


@pytest.fixture(scope="module", params=cases("necrosis"))
def solved(request):
    case = request.param
    return case, necrosis_stress(*_args(case)), necrosis_stress_numerical(*_args(case))


def test_closed_form_reproduces_published(solved):
    # Daniel 2004 Tab. 5.5, hip A with necrosis: 7814 m⁻², Θ = 29.97°.
    case, res, _ = solved
    assert res.valid
    assert_allclose(res.stress.p_max, case["pmax_bw"], rtol=0.005)
    assert abs(np.degrees(res.stress.pole_theta) - case["pole_theta_deg"]) < 0.1


def test_closed_form_agrees_with_quadrature_oracle(solved):
    case, res, num = solved
    assert_allclose(res.stress.p_max, num.p_max, rtol=0.005)
    assert abs(np.degrees(res.stress.pole_theta - num.pole_theta)) < 0.1
    assert_allclose(res.stress.pole, num.pole, atol=2e-3)


def test_oracle_reproduces_published_numerical_values(solved):
    # The spec's direct numerical integration: 7808 m⁻², 29.96°.
    case, _, num = solved
    assert_allclose(num.p_max, case["numerical_pmax_bw"], rtol=0.005)
    assert abs(np.degrees(num.pole_theta) - case["numerical_pole_theta_deg"]) < 0.1


def test_full_chain_with_necrosis():
    a = analyse_hip(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, 32 * DEG,
                    cap=NecroticCap(4 * DEG, np.pi, 28 * DEG))
    assert a.necrosis is not None and a.necrosis.valid
    assert_allclose(a.necrosis.stress.p_max, 7814, rtol=0.005)
    assert abs(np.degrees(a.necrosis.stress.pole_theta) - 29.97) < 0.1
    # The necrotic cap takes load off the pole region: the peak roughly doubles.
    assert a.necrosis.stress.p_max > 2 * a.stress.p_max


@pytest.mark.parametrize(("theta_n", "phi_n", "size"),
                         [(4, 180, 28), (10, 90, 15), (15, 0, 20), (5, 250, 10)])
def test_stress_field_with_cap_integrates_back_to_R(theta_n, phi_n, size):
    R = frontal_force(2.78, 7.29 * DEG)
    ce, r = 32 * DEG, 0.0225
    res = necrosis_stress(R, ce, r, theta_n * DEG, phi_n * DEG, size * DEG)
    assert res.valid, res.message
    pts, w = sphere_grid(1000, 2000)
    frame = acetabular_frame(ce)
    cap_c = frame.T @ cap_direction(theta_n * DEG, phi_n * DEG, ce)
    p = stress_field(pts, res.stress.pole, res.stress.p0, frame[2], cap_centre=cap_c,
                     cap_radius=size * DEG)
    back = -(p * w) @ pts * r**2
    assert_allclose(np.linalg.norm(back), np.linalg.norm(R), rtol=1e-3)
    ang = np.degrees(np.arccos(back @ R / np.linalg.norm(back) / np.linalg.norm(R)))
    assert ang < 0.05


def test_cap_matrix_matches_quadrature():
    c = np.array([0.3, -0.2, 0.9])
    c /= np.linalg.norm(c)
    pts, w = sphere_grid(800, 1600)
    inside = pts @ c > np.cos(0.4)
    num = (pts[inside] * w[inside, None]).T @ pts[inside]
    assert_allclose(cap_load(c, 0.4), num, atol=5e-5)


def test_zero_cap_oracle_equals_intact():
    R = frontal_force(2.78, 7.29 * DEG)
    intact = contact_stress(R, 32 * DEG, 0.0225)
    num = necrosis_stress_numerical(R, 32 * DEG, 0.0225, 0.0, 0.0, 0.0)
    assert_allclose(num.p_max, intact.p_max, rtol=1e-3)
    assert abs(np.degrees(num.pole_theta - intact.pole_theta)) < 0.02


def test_cap_beyond_lateral_rim_is_reported_not_computed():
    R = frontal_force(2.78, 7.29 * DEG)
    res = necrosis_stress(R, 32 * DEG, 0.0225, 10 * DEG, np.pi, 28 * DEG)  # 10 + 28 > 32
    assert not res.valid and res.stress is None
    assert res.reason == "cap_beyond_lateral_rim"
    assert "rim" in (res.message or "")
    with pytest.raises(ModelDomainError, match="beyond the acetabular rim"):
        necrosis_stress(R, 32 * DEG, 0.0225, 10 * DEG, np.pi, 28 * DEG, strict=True)


def test_cap_crossing_medial_border_is_reported_not_computed():
    # A large medial cap reaches more than 90° from the pole (the quadrature's pole
    # too: 99.8° for the far edge of the cap).
    R = frontal_force(2.78, 7.29 * DEG)
    res = necrosis_stress(R, 32 * DEG, 0.0225, 70 * DEG, 0.0, 40 * DEG)
    assert not res.valid and res.reason == "cap_crosses_medial_border"


def test_large_cap_about_the_axis_is_solved_not_refused():
    # ϑN = 60° medial, ϑ0 = 40°: the cap nearly centred on the acetabular axis (58° from
    # the vertical). Newton from the intact pole converged to a root of the closed form
    # beyond the rim, with the cap across the border, and the hip used to be refused as
    # "cap_crosses_medial_border" (this test asserted so). The true pole, Θ = −16.44°,
    # keeps the whole cap 83.6° from it: the closed form holds and matches the quadrature.
    R = frontal_force(2.78, 7.29 * DEG)
    args = (R, 32 * DEG, 0.0225, 60 * DEG, 0.0, 40 * DEG)
    res = necrosis_stress(*args)
    assert res.valid and not res.pole_in_cap
    num = necrosis_stress_numerical(*args)
    assert_allclose(res.stress.p_max, num.p_max, rtol=2e-4)
    assert abs(np.degrees(res.stress.pole_theta - num.pole_theta)) < 0.01


def test_pole_outside_cap_peak_is_p0():
    R = frontal_force(2.78, 7.29 * DEG)
    res = necrosis_stress(R, 32 * DEG, 0.0225, 20 * DEG, 0.0, 10 * DEG)  # small medial cap
    assert res.valid and not res.pole_in_cap
    assert res.stress.p_max == res.stress.p0


def test_necrosis_inputs_are_range_checked():
    R = frontal_force(2.78, 7.29 * DEG)
    with pytest.raises(InputRangeError, match=r"necrosis_size_deg .*1 and 60 deg; 75 deg"):
        necrosis_stress(R, 32 * DEG, 0.0225, 4 * DEG, np.pi, 75 * DEG)


@pytest.mark.parametrize(("force_bw", "theta_r_deg", "ce_deg"),
                         [(2.78, 7.29, 32.0), (3.2, 12.0, 15.0), (3.0, 9.0, 5.0)])
def test_every_cap_is_either_solved_as_the_oracle_or_explained(force_bw, theta_r_deg, ce_deg):
    # Caps medial, anterior, lateral and posterior, small to large, on a normal, a
    # borderline and a dysplastic hip. A valid closed form must match the quadrature;
    # an invalid one must say why, and for a crossing the quadrature must agree that
    # the cap reaches beyond 90° from the pole.
    R = frontal_force(force_bw, theta_r_deg * DEG)
    ce, r = ce_deg * DEG, 0.025
    frame = acetabular_frame(ce)
    reasons = set()
    for theta_n in (4.0, 30.0, 50.0):
        for phi_n in (0.0, 90.0, 180.0, 270.0):
            for size in (10.0, 28.0):
                args = (R, ce, r, theta_n * DEG, phi_n * DEG, size * DEG)
                res = necrosis_stress(*args)
                if res.valid:
                    num = necrosis_stress_numerical(*args, n_theta=360, n_phi=720)
                    assert_allclose(res.stress.p_max, num.p_max, rtol=0.005)
                    continue
                reasons.add(res.reason)
                assert res.reason in ("cap_beyond_lateral_rim", "cap_crosses_medial_border")
                if res.reason == "cap_crosses_medial_border":
                    num = necrosis_stress_numerical(*args, n_theta=360, n_phi=720)
                    c = cap_direction(theta_n * DEG, phi_n * DEG, ce)
                    angle = np.arccos(np.clip(c @ (frame @ num.pole), -1, 1))
                    assert angle + size * DEG > np.pi / 2
    if ce_deg == 5.0:  # the dysplastic hip meets both limits of the model
        assert reasons == {"cap_beyond_lateral_rim", "cap_crosses_medial_border"}


def test_load_at_the_rim_with_a_cap_is_refused_not_nan():
    # Found by the property test of the figures: ϑCE + ϑR = 0.0625°, a 1° cap at the
    # top. The quadrature's Newton iteration met a pole carrying no load (|F| = 0) and
    # used to return a NaN pole, which the closed form then took as a valid result.
    # The intact hip (ϑ_F ≈ 0.19°) is now refused first, and the necrosis result says so.
    args = (frontal_force(1.0, 0.0), 0.0625 * DEG, 0.015, 1.0 * DEG, 0.0, 1.0 * DEG)
    res = necrosis_stress(*args)
    assert not res.valid and res.stress is None
    assert res.reason == "weight_bearing_area_too_small" and "ϑ_F" in (res.message or "")
    with pytest.raises(ModelDomainError):
        necrosis_stress_numerical(*args)
