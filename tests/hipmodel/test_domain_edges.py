"""The necrosis and reduction models at the edges of their domains: either a number that
matches an independent oracle, or a refusal with its reason — never a plausible-looking
number where a formula cancels or a solve is near-singular."""

import itertools

import mpmath as mp
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hipmodel._scalar import resultant_force_scalar
from hipmodel.force import _GROUP_INDEX, _NINE, _geometry, resultant_force
from hipmodel.geometry import acetabular_frame
from hipmodel.necrosis import (
    cap_direction,
    cap_load,
    necrosis_stress,
    necrosis_stress_numerical,
)
from hipmodel.stress import frontal_force
from hipmodel.validation import PARAMETERS
from tests.hipmodel import mp_oracle as orc

DEG = np.pi / 180

# (R/W_B, ϑR, ϑCE, ϑN, φN, ϑ0) [deg] and the expected outcome (None: a valid result).
NECROSIS_EDGES = [
    ((2.78, 7.29, 32.0, 4.0, 180.0, 28.0), None),  # hip A: the cap touches the rim
    ((2.78, 7.29, 32.0, 4.0 - 1e-6, 180.0, 28.0), None),
    ((2.78, 7.29, 32.0, 31.0 - 1e-3, 180.0, 1.0), None),  # the smallest cap, at the rim
    ((2.78, 7.29, 32.0, 31.0 + 1e-3, 180.0, 1.0), "cap_beyond_lateral_rim"),
    ((3.0, 9.0, 5.0, 4.0 - 1e-6, 180.0, 1.0), None),  # dysplastic, at the rim
    ((3.0, 9.0, 5.0, 0.0, 0.0, 5.0), None),
    ((2.5, 7.0, -3.0, 10.0, 0.0, 1.0), None),  # ϑCE + ϑR = 4° (ϑ_F = 12°)
    ((2.5, 7.0, -3.0, 30.0, 90.0, 10.0), "cap_beyond_lateral_rim"),
    ((2.5, 7.0, -3.5, 20.0, 0.0, 5.0), "cap_crosses_medial_border"),
    ((2.5, 7.0, -3.7, 20.0, 0.0, 5.0), "weight_bearing_area_too_small"),  # ϑ_F 9.9°
    ((2.78, 7.29, 32.0, 60.0, 0.0, 29.0), None),  # medial, just inside the border
    ((2.78, 7.29, 32.0, 60.0, 0.0, 40.0), None),  # about the axis: used to be refused
    ((2.78, 7.29, 32.0, 60.0, 0.0, 50.0), None),
    ((2.78, 7.29, 32.0, 70.0, 0.0, 40.0), "cap_crosses_medial_border"),
    ((2.78, 7.29, 32.0, 89.0, 0.0, 1.0), "cap_crosses_medial_border"),
    ((3.2, 12.0, 15.0, 50.0, 270.0, 28.0), "cap_beyond_lateral_rim"),
]


@pytest.mark.parametrize(("case", "reason"), NECROSIS_EDGES)
def test_necrosis_at_the_edges_matches_the_quadrature_or_says_why(case, reason):
    R_bw, tr, ce, tn, pn, size = case
    args = (frontal_force(R_bw, tr * DEG), ce * DEG, 0.025, tn * DEG, pn * DEG, size * DEG)
    res = necrosis_stress(*args)
    assert res.reason == reason
    if reason is None:
        num = necrosis_stress_numerical(*args, n_theta=360, n_phi=720)
        # The quadrature's own error at this grid is ~5e-4 in p_max and 0.01° in Θ.
        assert_allclose(res.stress.p_max, num.p_max, rtol=1e-3)
        assert abs(np.degrees(res.stress.pole_theta - num.pole_theta)) < 0.02
        return
    assert res.stress is None and res.message
    if reason == "cap_crosses_medial_border":
        num = necrosis_stress_numerical(*args, n_theta=360, n_phi=720)
        c = cap_direction(tn * DEG, pn * DEG, ce * DEG)
        angle = np.arccos(np.clip(c @ (acetabular_frame(ce * DEG) @ num.pole), -1, 1))
        assert angle + size * DEG > np.pi / 2


@pytest.mark.parametrize("size_deg", [1.0, 0.06, 5.0, 28.0, 60.0])
def test_cap_matrix_matches_50_digits_for_small_caps(size_deg):
    # α = π (cos³ϑ0/3 − cos ϑ0 + 2/3) ≈ πϑ0⁴/4 used to lose 9 digits at ϑ0 = 1°.
    t0 = size_deg * DEG
    M = cap_load(np.array([0.0, 0.0, 1.0]), t0)
    with mp.workdps(50):
        k = mp.cos(mp.mpf(t0))
        alpha = mp.pi * (k**3 / 3 - k + mp.mpf(2) / 3)
        beta = 2 * mp.pi * (1 - k**3) / 3
        assert float(abs(M[0, 0] - alpha) / alpha) < 1e-14
        assert float(abs(M[2, 2] - beta) / beta) < 1e-14


def _box(n, seed):
    names = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")
    lo = np.array([PARAMETERS[k].minimum for k in names]) * 1e-3
    hi = np.array([PARAMETERS[k].maximum for k in names]) * 1e-3
    rng = np.random.default_rng(seed)
    corners = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    return np.concatenate([corners, rng.uniform(lo, hi, (n, 5))]), lo, hi


def _moment_matrix(hips):
    (px, py, pz), (fx, fy, fz) = _geometry(*hips.T)
    dx, dy, dz = fx - px, fy - py, fz - pz
    k = _NINE.pcsa[:, None] / np.sqrt(dx * dx + dy * dy + dz * dz)
    ax, ay, az = dx * k, dy * k, dz * k
    m = np.stack([py * az - pz * ay, pz * ax - px * az, px * ay - py * ax])
    return np.moveaxis(np.stack([sum(m[:, i] for i in idx) for idx in _GROUP_INDEX], 1), -1, 0)


def test_reduction_system_is_never_near_singular_within_the_input_ranges():
    # The 3×3 moment system of §2 over the whole input box (its 32 corners and 20000
    # random pelvises): condition number below 25 and |det| ≥ 2e-13 m⁹, five orders
    # above the 1e-18 guard of the solver. A near-singular solve cannot happen for
    # inputs that pass the range checks.
    hips, _, _ = _box(20000, 3)
    M = _moment_matrix(hips)
    assert np.linalg.cond(M).max() < 25
    assert np.abs(np.linalg.det(M)).min() > 1e-13


def test_reduction_model_matches_50_digits_also_where_a_tension_vanishes():
    # Random pelvises, the corners of the input box and pelvises bisected onto the
    # boundary σ_g = 0 of the model's validity: R and the tensions match the 6×6 system
    # solved at 50 digits; at the boundary the sign of a tension of ~1e-14 m⁻² (round-off
    # of tensions of ~1000) may go either way, and R is continuous there.
    hips, lo, hi = _box(60, 8)
    rng = np.random.default_rng(9)
    boundary = []
    while len(boundary) < 12:
        a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
        va, vb = (bool(resultant_force(*h, strict=False).valid) for h in (a, b))
        if va == vb:
            continue
        for _ in range(60):
            m = 0.5 * (a + b)
            if bool(resultant_force(*m, strict=False).valid) == va:
                a = m
            else:
                b = m
        boundary.append(a if va else b)
    hips = np.concatenate([hips, boundary])
    res = resultant_force(*hips.T, strict=False)
    n_valid = 0
    for i, hip in enumerate(hips):
        R_o, s_o, _ = orc.reduction(*(float(v) for v in hip))
        s_max = max(abs(float(s)) for s in s_o)
        s_min = min(float(s) for s in s_o)
        if abs(s_min) > 1e-12 * s_max:
            assert bool(res.valid[i]) is (s_min > 0), i
        if not res.valid[i]:
            continue
        n_valid += 1
        norm = float(mp.sqrt(sum(r * r for r in R_o)))
        for k in range(3):
            assert abs(res.R[i, k] - float(R_o[k])) < 1e-14 * norm
            assert abs(res.tensions[i, k] - float(s_o[k])) < 1e-14 * s_max
        one = resultant_force_scalar(*(float(v) for v in hip))
        assert one is not None
        np.testing.assert_array_equal(one.R, res.R[i])
    assert n_valid > 40
    assert np.min(np.abs(res.tensions[-12:][res.valid[-12:]])) < 1e-10  # on the boundary
