"""Physiognomic cup (hip-models.md §8, §4): a cup with a fixed hole against an oracle
built here — the hole and the cup axis placed in the pelvic frame from their definitions,
and the stress found by Newton on the 3-vector q = p0 r² P of the general integral
``Σ w max(0, n·q) n = −F`` over a fine grid of the hemisphere less the hole (no direction
equations, no closed form, no peak rule)."""

from __future__ import annotations

import mpmath as mp
import numpy as np
import pytest
from numpy.testing import assert_allclose

from hipmodel.activity import DYSPLASTIC_BETA, GAMMA, NORMAL_BETA, synthetic_walking
from hipmodel.cup import (
    DEFAULT_HOLE,
    CupHole,
    check_hole,
    cup_stress,
    cup_stress_single,
    hole_centre,
    medial_azimuth,
)
from hipmodel.geometry import sphere_grid
from hipmodel.necrosis import cap_load, cap_pole
from hipmodel.stress import hemisphere_load, measured_force_stress, pelvic_to_acetabular
from hipmodel.validation import InputRangeError, ModelDomainError
from tests.hipmodel.rotations import rx, rz

DEG = np.pi / 180
R_CUP = 0.027


def _cup_basis(beta, gamma):
    """Rows m, e2, a in the pelvic frame: the cup axis a (the rotated x axis of
    Rz(γ) Rx(β), §3.4), the medial direction projected off it, and a × m."""
    a = (rz(gamma) @ rx(beta)).T @ np.array([1.0, 0.0, 0.0])
    x = np.array([1.0, 0.0, 0.0])
    m = x - (x @ a) * a
    m /= np.linalg.norm(m)
    return np.stack([m, np.cross(a, m), a])


def oracle(F_bw, hole, beta, gamma, r=R_CUP, n=(400, 800)):
    """p_max, Θ_a, Φ_a (from the medial meridian), p0 and the hole's angle from the pole
    by quadrature of the general integral; hole=None for the intact cup."""
    B = _cup_basis(beta, gamma)
    loc, w = sphere_grid(n[0], n[1], np.pi / 2)  # axis-aligned: the rim is a cell edge
    pts = loc @ B
    c = None
    if hole is not None:
        c = B.T @ np.array([np.sin(hole.theta) * np.cos(hole.phi),
                            np.sin(hole.theta) * np.sin(hole.phi), np.cos(hole.theta)])
        keep = pts @ c <= np.cos(hole.size)
        pts, w = pts[keep], w[keep]
    L = -np.asarray(F_bw, dtype=float)
    q = L * 3 / (2 * np.pi)
    for _ in range(60):
        on = pts @ q > 0
        f = (w[on, None] * pts[on]).T @ (pts[on] @ q) - L
        J = (w[on, None] * pts[on]).T @ pts[on]
        step = np.linalg.solve(J, f)
        q = q - step
        if np.linalg.norm(step) < 1e-13 * np.linalg.norm(q):
            break
    p0 = np.linalg.norm(q) / r**2
    P = q / np.linalg.norm(q)
    s = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    cands = [pts, P[None], np.cos(s)[:, None] * B[0] + np.sin(s)[:, None] * B[1]]
    if c is not None:
        t1 = np.cross(c, B[2]) if abs(c @ B[2]) < 0.99 else np.cross(c, B[0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(c, t1)
        cands.append(np.cos(hole.size) * c + np.sin(hole.size)
                     * (np.cos(s)[:, None] * t1 + np.sin(s)[:, None] * t2))
    allc = np.concatenate(cands)
    ok = allc @ B[2] >= -1e-12
    if c is not None:
        ok &= allc @ c <= np.cos(hole.size) + 1e-12
    pmax = p0 * float(np.max(np.where(ok, allc @ P, -np.inf)))
    Pl = B @ P
    theta_a = float(np.arctan2(np.hypot(Pl[0], Pl[1]), Pl[2]))
    phi_a = float(np.arctan2(Pl[1], Pl[0]))
    angle = None if c is None else float(np.arccos(np.clip(P @ c, -1, 1)))
    return pmax, theta_a, phi_a, p0, angle


def _walk(i):
    t, F = synthetic_walking()
    return F[i] / 100


FORCES = {"heel_strike": _walk(15), "mid_stance": _walk(32), "push_off": _walk(48),
          "swing": _walk(80),
          "stair_like": 2.6 * np.array([0.35, -0.25, -0.9]) / np.linalg.norm([0.35, -0.25, -0.9])}


@pytest.mark.parametrize("force", ["heel_strike", "push_off", "swing", "stair_like"])
@pytest.mark.parametrize(("size", "theta", "phi"),
                         [(20, 40, 0), (25, 55, 20), (12, 50, 95), (15, 20, 200),
                          (30, 45, 300)])
def test_hole_matches_the_quadrature_oracle(force, size, theta, phi):
    # Medial holes (the physiognomic cup), one under the pole (pole inside the hole,
    # peak on its border), lateral and posterior ones, normal orientation.
    hole = CupHole(size * DEG, theta * DEG, phi * DEG)
    F = FORCES[force]
    res = cup_stress(F, hole)
    pmax, ta, pa, p0, angle = oracle(F, hole, NORMAL_BETA, GAMMA)
    if not res.hole.valid[0]:
        # Refused only where the oracle's hole really lies across the loaded border.
        assert res.hole.reason[0] == "hole_crosses_loaded_border"
        assert angle - size * DEG < np.pi / 2 < angle + size * DEG
        return
    assert_allclose(res.hole.p_max[0], pmax, rtol=1e-3)
    assert_allclose(res.hole.p0[0], p0, rtol=1e-3)
    assert abs(np.degrees(res.hole.theta_a[0] - ta)) < 0.02
    assert abs(np.degrees(np.angle(np.exp(1j * (res.hole.phi_a[0] - pa))))) < 0.05
    assert res.hole.pole_in_hole[0] == (angle < size * DEG)


@pytest.mark.parametrize("force", list(FORCES))
def test_intact_cup_matches_the_quadrature_oracle(force):
    res = cup_stress(FORCES[force], DEFAULT_HOLE)
    pmax, ta, pa, _, _ = oracle(FORCES[force], None, NORMAL_BETA, GAMMA)
    assert_allclose(res.intact.p_max[0], pmax, rtol=1e-3)
    assert abs(np.degrees(res.intact.theta_a[0] - ta)) < 0.02
    assert abs(np.degrees(np.angle(np.exp(1j * (res.intact.phi_a[0] - pa))))) < 0.05


def test_pole_inside_the_hole_is_solved_and_peaks_on_its_border():
    F = FORCES["heel_strike"]
    intact = cup_stress_single(F, DEFAULT_HOLE)
    # A hole centred on the intact pole.
    hole = CupHole(12 * DEG, float(intact.intact.theta_a[0]),
                   float(np.mod(intact.intact.phi_a[0], 2 * np.pi)))
    res = cup_stress_single(F, hole)
    assert res.hole.pole_in_hole[0]
    assert res.hole.p_max[0] < res.hole.p0[0]
    pmax, *_ = oracle(F, hole, NORMAL_BETA, GAMMA)
    assert_allclose(res.hole.p_max[0], pmax, rtol=1e-3)
    assert res.pmax_ratio[0] > 1.05  # the load moves off the pole region


@pytest.mark.parametrize(("size", "theta", "phi"), [(15, 65, 85), (25, 62, 80)])
def test_dysplastic_pole_beyond_the_rim_with_a_superior_hole(size, theta, phi):
    # β = 10°: the pole lies beyond the rim; a hole on the loaded (superior) side.
    hole = CupHole(size * DEG, theta * DEG, phi * DEG)
    F = FORCES["heel_strike"]
    res = cup_stress(F, hole, beta=DYSPLASTIC_BETA)
    assert res.intact.theta_a[0] > np.pi / 2
    pmax, ta, _, _, angle = oracle(F, hole, DYSPLASTIC_BETA, GAMMA)
    assert res.hole.valid[0], res.hole.reason[0]
    assert_allclose(res.hole.p_max[0], pmax, rtol=2e-3)
    assert abs(np.degrees(res.hole.theta_a[0] - ta)) < 0.03
    assert res.hole.p_max[0] > res.intact.p_max[0]


def test_hole_wholly_outside_the_loaded_area_changes_nothing():
    # Dysplastic orientation: the default medial hole lies > 90° from the pole.
    F = FORCES["heel_strike"]
    res = cup_stress_single(F, DEFAULT_HOLE, beta=DYSPLASTIC_BETA)
    assert res.hole.hole_unloaded[0] and res.hole_margin[0] > 0
    assert res.hole.p_max[0] == res.intact.p_max[0]
    assert res.pmax_ratio[0] == 1.0 and res.pole_shift[0] == 0.0
    pmax, *_ = oracle(F, DEFAULT_HOLE, DYSPLASTIC_BETA, GAMMA)
    assert_allclose(res.hole.p_max[0], pmax, rtol=1e-3)


def test_intact_numbers_are_the_activity_model():
    t, F = synthetic_walking()
    res = cup_stress(F / 100)
    ref = measured_force_stress(F / 100, NORMAL_BETA, GAMMA, R_CUP)
    assert_allclose(res.intact.p_max, ref.p_max, rtol=1e-14)
    assert_allclose(res.intact.theta_a, ref.theta_a, rtol=1e-14)


def test_small_hole_tends_to_the_intact_cup():
    # Removing a cap of area ~ π ϑ0² changes p_max by O(ϑ0²) and moves the pole by
    # O(ϑ0²): halving the hole quarters both, down to the smallest input (1°).
    F = FORCES["heel_strike"]
    rel, shift = [], []
    for size_deg in (8.0, 4.0, 2.0, 1.0):
        res = cup_stress_single(F, CupHole(size_deg * DEG, 45 * DEG, 60 * DEG))
        rel.append((res.pmax_ratio[0] - 1.0) / size_deg**2)
        shift.append(res.pole_shift[0] / size_deg**2)
    assert min(rel) > 0
    assert_allclose(rel, rel[-1], rtol=0.05)
    assert_allclose(shift, shift[-1], rtol=0.05)
    assert rel[-1] < 1e-3  # a 1° hole: < 0.1 %


def test_vanishing_cap_gives_the_intact_pole():
    # Below the range of the inputs (1°), the core itself: a 1e-4 rad cap.
    F = FORCES["heel_strike"]
    d = pelvic_to_acetabular(-F, NORMAL_BETA, GAMMA)
    d /= np.linalg.norm(d)
    intact = measured_force_stress(F, NORMAL_BETA, GAMMA, R_CUP)
    P0 = np.array([np.sin(intact.theta_a) * np.cos(intact.phi_a),
                   np.sin(intact.theta_a) * np.sin(intact.phi_a), np.cos(intact.theta_a)])
    c = np.array([np.sin(0.7), 0.0, np.cos(0.7)])
    P, why = cap_pole(d, c, 1e-4, P0)
    assert why is None
    assert np.degrees(np.arccos(min(1.0, P @ P0))) < 1e-6
    p0 = np.linalg.norm(F) / (R_CUP**2 * np.linalg.norm(hemisphere_load(P) - cap_load(c, 1e-4) @ P))
    assert_allclose(p0, intact.p0, rtol=1e-7)


@pytest.mark.parametrize("size", [1e-6, 1e-4, 1e-2, 0.3, 0.8])
def test_cap_matrix_against_mpmath(size):
    # The two coefficients of the cap integral, cos³ϑ0/3 − cos ϑ0 + 2/3 and 1 − cos³ϑ0,
    # cancel for a small hole; cap_load must keep full relative accuracy.
    mp.mp.dps = 50
    k = mp.cos(mp.mpf(size))
    alpha = float(mp.pi * (k**3 / 3 - k + mp.mpf(2) / 3))
    beta = float(mp.mpf(2) / 3 * mp.pi * (1 - k**3))
    M = cap_load(np.array([0.0, 0.0, 1.0]), size)
    assert_allclose(M[0, 0], alpha, rtol=1e-13)
    assert_allclose(M[2, 2], beta, rtol=1e-13)


def test_constant_force_over_an_activity_equals_the_single_force_at_every_sample():
    # A hole fixed in the acetabulum: the same force at every sample gives the same
    # answer at every sample; interleaved forces (continuation starts from a different
    # pole) too.
    A, B = FORCES["heel_strike"], FORCES["stair_like"]
    hole = CupHole(25 * DEG, 40 * DEG, 10 * DEG)
    one_a, one_b = cup_stress_single(A, hole), cup_stress_single(B, hole)
    series = cup_stress(np.stack([A, A, A, B, A, B, B, A]), hole)
    assert series.hole.valid.all()
    for i, which in enumerate("AAABABBA"):
        one = one_a if which == "A" else one_b
        for name in ("p_max", "p0", "theta_a", "phi_a"):
            assert_allclose(getattr(series.hole, name)[i], getattr(one.hole, name)[0],
                            rtol=1e-10, atol=1e-12)
            assert_allclose(getattr(series.intact, name)[i], getattr(one.intact, name)[0],
                            rtol=1e-14)


def test_activity_marks_invalid_samples_and_computes_the_rest():
    t, F = synthetic_walking()
    F = F / 100
    F[3] = np.nan
    F[4] = 0.0
    F[5] = -F[5]  # pulling the head out of the cup
    hole = CupHole(25 * DEG, 40 * DEG, 0.0)
    res = cup_stress(F, hole, beta=DYSPLASTIC_BETA)
    assert list(res.hole.reason[3:6]) == ["not_a_number", "zero_force",
                                          "force_outside_acetabulum"]
    crossing = res.hole.reason == "hole_crosses_loaded_border"
    assert crossing.any()  # this hole meets the loaded border during the cycle
    assert np.isnan(res.hole.p_max[~res.hole.valid]).all()
    assert np.isfinite(res.hole.p_max[res.hole.valid]).all()
    ok = res.hole.valid
    assert ok.sum() > 80
    # a crossing sample: the oracle's hole reaches across the border as well
    i = int(np.flatnonzero(crossing)[0])
    *_, angle = oracle(F[i], hole, DYSPLASTIC_BETA, GAMMA, n=(300, 600))
    assert angle - hole.size < np.pi / 2 < angle + hole.size


def test_hole_beyond_the_rim_is_refused_and_the_rim_itself_accepted():
    with pytest.raises(ModelDomainError, match="beyond the rim") as exc:
        cup_stress_single(FORCES["heel_strike"], CupHole(20 * DEG, 70.5 * DEG, 0.0))
    assert exc.value.reason == "hole_beyond_rim"
    check_hole(CupHole(20 * DEG, 70 * DEG, 0.0))  # touching the rim: inside the validity
    # ...and solved like the oracle there
    hole = CupHole(20 * DEG, 70 * DEG, 100 * DEG)
    res = cup_stress_single(FORCES["heel_strike"], hole)
    pmax, *_ = oracle(FORCES["heel_strike"], hole, NORMAL_BETA, GAMMA)
    assert_allclose(res.hole.p_max[0], pmax, rtol=1e-3)


def test_single_force_outside_validity_is_refused_with_the_reason():
    with pytest.raises(ModelDomainError) as exc:
        cup_stress_single(np.array([0.0, 0.0, 0.0]))
    assert exc.value.reason == "zero_force"
    with pytest.raises(ModelDomainError) as exc:
        cup_stress_single(FORCES["heel_strike"], CupHole(30 * DEG, 55 * DEG, 270 * DEG))
    assert exc.value.reason == "hole_crosses_loaded_border"
    assert "border of the loaded area" in str(exc.value)


@pytest.mark.parametrize(("field", "hole"), [
    ("hole_size_deg", CupHole(0.5 * DEG, 40 * DEG, 0.0)),
    ("hole_size_deg", CupHole(50 * DEG, 10 * DEG, 0.0)),
    ("hole_theta_deg", CupHole(10 * DEG, 95 * DEG, 0.0)),
    ("hole_phi_deg", CupHole(10 * DEG, 40 * DEG, 400 * DEG)),
])
def test_hole_inputs_are_range_checked(field, hole):
    with pytest.raises(InputRangeError, match=field) as exc:
        cup_stress(FORCES["heel_strike"], hole)
    assert exc.value.field == field


def test_the_hole_is_placed_from_the_medial_meridian():
    # φH = 0 puts the centre in the plane of the axis and the pelvic medial direction,
    # on its medial side; φH = 90° on the superior side (both published orientations).
    for beta in (NORMAL_BETA, DYSPLASTIC_BETA):
        B = _cup_basis(beta, GAMMA)
        assert medial_azimuth(beta, GAMMA) == pytest.approx(0.0, abs=1e-12)
        c0 = hole_centre(CupHole(10 * DEG, 40 * DEG, 0.0), beta, GAMMA)
        c0_p = B.T @ c0
        assert c0_p @ np.cross(B[2], [1.0, 0, 0]) == pytest.approx(0.0, abs=1e-12)
        assert c0_p[0] > (c0_p @ B[2]) * B[2][0]  # medial of the axis
        c90 = B.T @ hole_centre(CupHole(10 * DEG, 40 * DEG, 90 * DEG), beta, GAMMA)
        assert c90 @ B[1] > 0 and B[1][2] > 0  # e2 has a superior part
    with pytest.raises(ModelDomainError) as exc:
        medial_azimuth(NORMAL_BETA, 0.0)
    assert exc.value.reason == "medial_direction_along_axis"
