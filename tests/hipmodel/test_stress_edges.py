"""The contact-stress model near the edges of its domain, against a 50-digit oracle.

As ϑCE + ϑR → 0⁺ the load approaches the lateral rim, the pole Θ_a → 180° and the
published form of the pole equation cancels catastrophically (it used to return
p_max ≈ 1e-5 MPa as a valid result for ϑCE = −6.9999°, ϑR = 7°). Every number the model
gives must match the oracle of ``mp_oracle`` (the specification's formulas at 50 digits),
and a weight-bearing area below ϑ_F = 10° must be refused with its reason.
"""

import math

import mpmath as mp
import numpy as np
import pytest
from numpy.testing import assert_array_equal

from hipmodel import analyse_force, analyse_hip
from hipmodel._scalar import contact_stress_frontal_scalar
from hipmodel.necrosis import necrosis_stress
from hipmodel.stress import (
    MIN_FUNCTIONAL_ANGLE,
    MIN_FUNCTIONAL_ANGLE_DEG,
    acetabular_stress,
    contact_stress,
    contact_stress_frontal,
    frontal_force,
    hemisphere_load,
    measured_force_stress,
    pelvic_to_acetabular,
    pole_angle,
)
from hipmodel.validation import PARAMETERS, ModelDomainError
from tests.hipmodel import mp_oracle as orc

MM, DEG = 1e-3, np.pi / 180
RTOL = 1e-12  # measured: ≤ 2e-15 over the whole domain (3e-15 for G_p)
STRESS_FIELDS = ("pole", "pole_theta", "pole_phi", "theta_a", "p0", "p_max",
                 "gradient_index", "functional_angle", "pole_in_weight_bearing_area",
                 "valid", "reason")

# The issue's case: R = 2.5 W_B, ϑR = 7°, r = 25 mm, ϑCE = −7° + ε, as the CLI builds it.
ISSUE_EPS_DEG = [20.0, 10.0, 5.0, 3.4, 3.35, 3.3, 3.0, 2.0, 1.0] + [10.0**-k for k in range(1, 10)]


def _issue_inputs(eps_deg):
    return 2.5, math.radians(7.0), math.radians(-7.0 + eps_deg), 25 * MM


def _check_against(s, o, i=None, *, frontal=True):
    """Every quantity of StressResult ``s`` (hip ``i``) against oracle ``o``."""
    pick = (lambda v: np.asarray(v)[i]) if i is not None else (lambda v: np.asarray(v))
    for name in ("p0", "p_max", "functional_angle"):
        assert orc.rel(pick(getattr(s, name)), getattr(o, name)) < RTOL, name
    assert abs(float(pick(s.theta_a)) - float(o.theta_a)) < 1e-15 * 4 + RTOL * float(o.theta_a)
    scale = float(o.p0) / 0.015  # G_p = (p0/r) cos ϑ_F: absolute where it crosses zero
    assert abs(float(pick(s.gradient_index)) - float(o.gradient_index)) < RTOL * (
        abs(float(o.gradient_index)) + 1e-3 * scale), "gradient_index"
    if frontal:
        assert abs(float(pick(s.pole_theta)) - float(o.theta)) < 1e-14, "pole_theta"


def test_oracle_is_converged_and_reproduces_hip_a():
    for eps in ("1e-11", "1e-4", "0.0582", "0.4", "1.2"):
        lo = orc.acetabular(2.5, eps, 0.025)
        with mp.workdps(90):
            orc_dps, orc.DPS = orc.DPS, 90
            try:
                hi = orc.acetabular(2.5, eps, 0.025)
            finally:
                orc.DPS = orc_dps
            # ≥ 18 digits left at ε = 1e-11 (d ≈ 2u³/3 costs 32 of the 50): far beyond
            # the 1e-12 the tests ask of the model.
            assert abs(lo.p_max - hi.p_max) / hi.p_max < 1e-17
            assert abs(lo.functional_angle - hi.functional_angle) / hi.functional_angle < 1e-17
    o = orc.frontal(2.78, 7.29 * DEG, 32 * DEG, 0.0225)  # Daniel 2004 Tab. 5.5
    assert round(float(o.p_max)) == 3596 and round(math.degrees(o.theta), 2) == 16.66
    # The asymptotics as ε → 0⁺: u ≈ 3ε, p0 ≈ R/(6 r² ε²), p_max ≈ R/(2 r² ε).
    e = mp.mpf("1e-9")
    o = orc.acetabular(2.5, e, 0.025)
    assert abs(o.functional_angle / (3 * e) - 1) < 1e-15
    assert abs(o.p0 * 6 * 0.025**2 * e**2 / 2.5 - 1) < 1e-15
    assert abs(o.p_max * 2 * 0.025**2 * e / 2.5 - 1) < 1e-15


def test_issue_case_p_max_grows_and_matches_the_oracle_in_both_paths():
    # With the limit lowered to zero the model's numbers are checked all the way to
    # ε = 1e-9°: in the vectorised path (one batch) and the one-hip float path.
    hips = [_issue_inputs(e) for e in ISSUE_EPS_DEG]
    R, tr, ce, r = (np.array(v) for v in zip(*hips, strict=True))
    batch = contact_stress_frontal(R, tr, ce, r, min_functional_angle=0.0)
    assert batch.valid.all()
    assert np.all(np.diff(batch.p_max) > 0)  # ε falls along the list: p_max grows
    for i, hip in enumerate(hips):
        o = orc.frontal(*hip)
        _check_against(batch, o, i)
        one = contact_stress_frontal_scalar(*hip, min_functional_angle=0.0)
        assert one is not None
        for f in STRESS_FIELDS:
            assert_array_equal(getattr(one, f), getattr(batch, f)[i], err_msg=f)
    # p_max·ε tends to R/(2r²) [m⁻²·rad]: 1e-9° gives 1.15e14 m⁻², 7.9e10 MPa at 70 kg.
    eps = np.array([float(orc.frontal(*h).eps) for h in hips])
    assert abs(batch.p_max[-1] * eps[-1] / (2.5 / (2 * 0.025**2)) - 1) < 1e-9


@pytest.mark.parametrize("path", ["frontal", "scalar", "general", "analyse_force"])
def test_issue_case_refused_below_the_limit_else_exact(path):
    # The product's paths with the default limit: a number matching the oracle where
    # ϑ_F ≥ 10°, a refusal that names the reason, the value and the limit where not.
    refused = 0
    for e in ISSUE_EPS_DEG:
        R, tr, ce, r = _issue_inputs(e)
        o = orc.frontal(R, tr, ce, r)
        expect_ok = float(o.functional_angle) >= MIN_FUNCTIONAL_ANGLE
        if path == "scalar":
            s = contact_stress_frontal_scalar(R, tr, ce, r)
            assert (s is not None) == expect_ok, e
            if s is not None:
                _check_against(s, o)
            refused += s is None
            continue
        try:
            if path == "frontal":
                s = contact_stress_frontal(R, tr, ce, r)
            elif path == "general":
                s = contact_stress(frontal_force(R, tr), ce, r)
            else:
                s = analyse_force(R, tr, r, ce, body_mass=70.0).stress
        except ModelDomainError as exc:
            assert not expect_ok, e
            assert exc.reason == "weight_bearing_area_too_small"
            msg = str(exc)
            tf = math.degrees(float(o.functional_angle))
            assert f"ϑ_F = {tf:.2f}°" in msg if tf >= 0.01 else f"ϑ_F = {tf:.2g}°" in msg
            assert "limit of 10°" in msg and "ϑCE + ϑR = " in msg and "66.8°" in msg
            refused += 1
            continue
        assert expect_ok, e
        _check_against(s, o)
    # 3.4° and more are computed (ϑ_F ≥ 10.2°); 3.3° and less refused (ϑ_F ≤ 9.9°).
    assert refused == sum(e < 3.34 for e in ISSUE_EPS_DEG) == 13


def test_refusal_in_batches_keeps_the_reason():
    ce = np.radians([-6.9999, -3.7, -3.6, 32.0, -10.0])
    s = contact_stress_frontal(2.5, math.radians(7.0), ce, 0.025, strict=False)
    assert s.valid.tolist() == [False, False, True, True, False]
    assert s.reason.tolist() == ["weight_bearing_area_too_small"] * 2 + ["", "",
                                                                         "force_outside_acetabulum"]
    assert np.isnan(s.p_max[[0, 1, 4]]).all() and np.isnan(s.pole[0]).all()
    with pytest.raises(ModelDomainError, match="for hip 0") as exc:
        contact_stress_frontal(2.5, math.radians(7.0), ce, 0.025)
    assert exc.value.reason == "weight_bearing_area_too_small"


def test_radiograph_chain_and_necrosis_refuse_a_tiny_area():
    # Hip A's pelvis (ϑR = 7.33°) with ϑCE = −5°: ϑ_F ≈ 7°, refused by the float path and
    # explained by the vectorised one; the necrosis model passes the reason on.
    hip = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225)
    with pytest.raises(ModelDomainError, match=r"ϑ_F = 7\.\d\d°") as exc:
        analyse_hip(*hip, -5 * DEG)
    assert exc.value.reason == "weight_bearing_area_too_small"
    R = frontal_force(2.78, 7.29 * DEG)
    res = necrosis_stress(R, -4 * DEG, 0.0225, 10 * DEG, 0.0, 5 * DEG)
    assert not res.valid and res.reason == "weight_bearing_area_too_small"
    assert "ϑ_F" in (res.message or "")


def _sweep_hips(n_each=60, seed=11):
    """Hips over the whole frontal domain: uniform over the input ranges, and log-dense
    at the lateral rim (ε → 0⁺), on the acetabular axis (ϑ_Ra → 0 from both sides), at
    the medial rim (ϑ_Ra → −90°, ϑCE + ϑR → 180°: inside the function's domain though
    beyond the clinical ranges), at the 10° limit and at the switch of the solver."""
    rng = np.random.default_rng(seed)
    ce_lo, ce_hi = PARAMETERS["ce_deg"].minimum, PARAMETERS["ce_deg"].maximum
    tr_lo, tr_hi = PARAMETERS["theta_r_deg"].minimum, PARAMETERS["theta_r_deg"].maximum
    tiny = 10.0 ** rng.uniform(-12, -1, n_each)  # [rad]
    parts = []
    ce = rng.uniform(ce_lo, ce_hi, 3 * n_each) * DEG
    tr = rng.uniform(tr_lo, tr_hi, 3 * n_each) * DEG
    parts.append((tr, ce))
    tr = rng.uniform(-40, 30, n_each) * DEG  # lateral rim: ϑCE = ε − ϑR ∈ [−30°, 40°]
    parts.append((tr, tiny - tr))
    ce = rng.uniform(45, ce_hi, n_each) * DEG  # axis: ϑCE + ϑR = 90° ± δ
    parts.append((np.pi / 2 - ce + rng.choice([-1, 1], n_each) * tiny, ce))
    ce = rng.uniform(45, ce_hi, n_each) * DEG  # medial rim: ϑCE + ϑR = 180° − ε
    parts.append((np.pi - ce - tiny, ce))
    eps = np.concatenate([MIN_FUNCTIONAL_ANGLE / 3 * (1 + rng.uniform(-0.03, 0.03, n_each)),
                          0.4 + rng.uniform(-1e-6, 1e-6, n_each)])
    tr = rng.uniform(-20, 20, eps.size) * DEG
    parts.append((tr, eps - tr))
    tr = np.concatenate([p[0] for p in parts])
    ce = np.concatenate([p[1] for p in parts])
    n = tr.size
    r = rng.choice([PARAMETERS["r_mm"].minimum, PARAMETERS["r_mm"].maximum, 25.0], n) * MM
    R = rng.uniform(PARAMETERS["force_bw"].minimum, PARAMETERS["force_bw"].maximum, n)
    keep = (ce >= ce_lo * DEG) & (ce <= ce_hi * DEG) & (np.abs(np.pi / 2 - ce - tr) < np.pi / 2)
    return R[keep], tr[keep], ce[keep], r[keep]


def test_random_sweep_over_the_whole_domain_matches_the_oracle_in_both_paths():
    R, tr, ce, r = _sweep_hips()
    assert R.size > 350
    batch = contact_stress_frontal(R, tr, ce, r, strict=False, min_functional_angle=0.0)
    product = contact_stress_frontal(R, tr, ce, r, strict=False)
    assert batch.valid.all()
    worst = 0.0
    small = 0
    for i in range(R.size):
        hip = (float(R[i]), float(tr[i]), float(ce[i]), float(r[i]))
        o = orc.frontal(*hip)
        _check_against(batch, o, i)
        worst = max(worst, orc.rel(batch.p_max[i], o.p_max))
        one = contact_stress_frontal_scalar(*hip, min_functional_angle=0.0)
        assert one is not None
        for f in STRESS_FIELDS:
            assert_array_equal(getattr(one, f), getattr(batch, f)[i], err_msg=f)
        # The product refuses exactly the hips whose area the oracle finds below 10°.
        too_small = float(o.functional_angle) < MIN_FUNCTIONAL_ANGLE
        small += too_small
        assert bool(product.valid[i]) is not too_small
        assert product.reason[i] == ("weight_bearing_area_too_small" if too_small else "")
        assert (contact_stress_frontal_scalar(*hip) is None) is too_small
    assert worst < RTOL
    assert 60 < small < R.size - 200


def test_random_sweep_of_the_general_path_matches_the_oracle():
    # Any direction of R (with a y part), through the 3-D acetabular frame; hips on the
    # axis (ϑ_Ra → 0, where arccos used to lose half the digits) and at the limit.
    rng = np.random.default_rng(5)
    R_bw, tr, ce, r = _sweep_hips(n_each=25, seed=5)
    R = frontal_force(R_bw, tr) + np.stack(
        [0 * R_bw, rng.choice([0.0, 1.0], R_bw.size) * rng.uniform(-0.5, 0.5, R_bw.size),
         0 * R_bw], -1)
    s = contact_stress(R, ce, r, strict=False)
    n_valid = 0
    for i in range(R_bw.size):
        o = orc.general(R[i], float(ce[i]), float(r[i]))
        ok = float(o.functional_angle) >= MIN_FUNCTIONAL_ANGLE
        assert bool(s.valid[i]) is ok
        if not ok:
            assert s.reason[i] == "weight_bearing_area_too_small" and np.isnan(s.p_max[i])
            continue
        n_valid += 1
        _check_against(s, o, i, frontal=False)
    assert n_valid > 100


def test_low_level_functions_take_the_complement():
    # pole_angle and acetabular_stress are accurate to the smallest ε when given it.
    eps = np.array([1e-300, 1e-150, 1e-30, 1e-11, 1e-6, 0.01, 0.3999999, 0.4, 1.0])
    acs = acetabular_stress(2.5, np.pi / 2 - eps, 0.0, 0.025, complement=eps)
    ta = pole_angle(np.pi / 2 - eps, complement=eps)
    assert_array_equal(ta, acs.theta_a)
    assert np.all(np.isfinite(acs.p_max)) and np.all(np.diff(acs.p_max) < 0)
    assert np.isinf(acs.p0[0])  # 1/ε² overflows: it really is beyond 1e308
    for i, e in enumerate(eps):
        if e < 1e-20:  # beyond the oracle's 50 digits: the asymptotics of the docstring
            assert abs(acs.functional_angle[i] / (3 * e) - 1) < 1e-15
            assert abs(acs.p_max[i] * 2 * 0.025**2 * e / 2.5 - 1) < 1e-15
            continue
        o = orc.acetabular(2.5, e, 0.025)
        for name in ("p0", "p_max", "functional_angle"):
            assert orc.rel(getattr(acs, name)[i], getattr(o, name)) < RTOL, (e, name)


def test_measured_forces_near_the_rim():
    # A measured load just inside the rim of the dysplastic orientation: refused (NaN)
    # below the limit of the weight-bearing area, exact above it.
    beta, gamma = 10 * DEG, 70.3 * DEG
    A = pelvic_to_acetabular(np.eye(3), beta, gamma)  # a rotation: L(F) = F @ A
    for eps, ok in ((1e-9, False), (0.05, False), (0.06, True), (0.2, True)):
        F = -2.5 * np.array([np.cos(eps), 0.3 * np.sin(eps), np.sin(eps)]) @ A.T
        s = measured_force_stress(F, beta, gamma, 0.027)
        la = pelvic_to_acetabular(-F, beta, gamma)  # the load the model sees
        with mp.workdps(50):
            x, y, z = (mp.mpf(float(v)) for v in la)
            o = orc.acetabular(mp.sqrt(x * x + y * y + z * z),
                               mp.atan2(z, mp.sqrt(x * x + y * y)), 0.027)
        assert bool(np.isfinite(s.p_max)) is ok
        if ok:
            for name in ("p0", "p_max", "functional_angle"):
                assert orc.rel(getattr(s, name), getattr(o, name)) < 1e-13, name


def test_hemisphere_load_near_the_opposite_pole():
    # ∫ max(0, n·P) n dΩ over the hemisphere for a pole 1e-2 … 1e-8 rad from −axis: the
    # term π − Θ + sin Θ cos Θ ≈ 2u³/3 used to cancel.
    with mp.workdps(50):
        for u in (1e-2, 1e-4, 1e-6, 1e-8):
            P = np.array([np.sin(u), 0.0, -np.cos(u)])
            th = mp.pi - mp.atan2(mp.mpf(float(P[0])), -mp.mpf(float(P[2])))
            d = mp.pi - th + mp.sin(th) * mp.cos(th)
            ref = [2 * (d * mp.mpf(float(P[0])) + mp.sin(th) ** 2 * -mp.cos(th)) / 3, 0,
                   2 * (d * mp.mpf(float(P[2])) + mp.sin(th) ** 3) / 3]
            got = hemisphere_load(P)
            norm = float(mp.sqrt(ref[0] ** 2 + ref[2] ** 2))
            for k in (0, 2):
                assert abs(got[k] - float(ref[k])) < RTOL * norm, (u, k)


def test_limit_constant_is_the_documented_one():
    assert MIN_FUNCTIONAL_ANGLE_DEG == 10.0
    assert MIN_FUNCTIONAL_ANGLE == pytest.approx(np.radians(10.0), rel=1e-15)
    # ϑ_F = 10° is reached at ϑCE + ϑR = 3.336° in the frontal plane.
    e = mp.findroot(lambda x: orc.acetabular(1, x, 0.02).functional_angle - mp.radians(10),
                    (mp.radians(3), mp.radians(3.5)), solver="illinois")
    assert abs(float(mp.degrees(e)) - 3.336) < 5e-4
