"""Nomograms (spec §7) and activities (spec §8, §3.4): worked example, rotation, validity."""

from __future__ import annotations

import numpy as np
import pytest

from hipmodel.activity import (
    DYSPLASTIC_BETA,
    GAMMA,
    NORMAL_BETA,
    activity_stress,
    synthetic_walking,
)
from hipmodel.force import resultant_force
from hipmodel.nomograms import (
    CHART_X,
    read_nomograms,
    reading_errors,
    synthetic_cohort,
)
from hipmodel.stress import acetabular_stress, contact_stress_frontal, measured_force_stress
from tests.hipmodel.rotations import rx, rz

#: Stated reading error (docs/nomograms.md): 95th percentile of |relative difference|
#: over the synthetic cohort of 200 hips, x varying ±10 mm about the chart's.
READING_ERROR_P95 = 0.07


def test_worked_example_within_the_reading_error() -> None:
    rd = read_nomograms(0.17, 0.045, 0.13, 0.04, np.radians(25), 0.025, 750.0)
    # §7 quotes ϑR ≈ 7°, R/W_B ≈ 3.1, nomogram 3.0 MPa, program 3.2 MPa
    assert rd.R_bw == pytest.approx(3.1, abs=0.15)
    assert rd.p_max / 1e6 == pytest.approx(3.0, abs=0.15)
    assert rd.direct["p_max"] / 1e6 == pytest.approx(3.2, abs=0.05)
    assert abs(rd.relative_difference) <= READING_ERROR_P95
    assert not rd.off_chart
    # the reading interpolates between drawn curves: exact on a drawn curve (z = 4 cm, C 4 cm)
    on = read_nomograms(0.17, 0.04, 0.135, 0.04, np.radians(25), 0.025, 750.0, CHART_X)
    f = resultant_force(0.17, 0.04, 0.135, 0.04, CHART_X)
    assert on.theta_R == pytest.approx(float(f.theta_R), abs=1e-12)


def test_cohort_reading_error_as_documented() -> None:
    cohort = synthetic_cohort()
    err = reading_errors(cohort)
    assert len(err) == 200
    assert err.mean() == pytest.approx(0.0266, abs=0.001)
    assert np.percentile(err, 95) <= READING_ERROR_P95
    # with the chart's x the error is only that of interpolating between curves
    assert reading_errors(cohort, use_chart_x=True).mean() < err.mean()


def test_nearest_rule_reads_one_drawn_curve() -> None:
    """§5.2.3.1: the nearest chart (C), panel (H) and curve (z, R/W_B), no interpolation."""
    from hipmodel.nomograms import J7_R_BW, j1_values, j2_values, j7_values

    l, C, H, z, ce = 0.17, 0.045, 0.13, 0.043, np.radians(25)
    rd = read_nomograms(l, C, H, z, ce, 0.025, 750.0, rule="nearest")
    assert rd.rule == "nearest"
    # nearest curve z = 4 cm; C 4.5 cm is a tie, taken by the lower chart (as chart_c);
    # H 13 cm is nearer the 13.5 cm panel than the 12 cm one
    assert rd.R_bw == pytest.approx(float(j1_values(l / 2, 0.04)), abs=1e-12)
    assert rd.theta_R == pytest.approx(float(j2_values(l / 2, 0.04, 0.135, 0.04)), abs=1e-12)
    near_r = min(J7_R_BW, key=lambda v: abs(v - rd.R_bw))
    assert rd.pr2_bw == pytest.approx(float(j7_values(rd.theta_R + ce, near_r)), abs=1e-12)
    interp = read_nomograms(l, C, H, z, ce, 0.025, 750.0)
    assert interp.rule == "interpolated" and interp.theta_R != rd.theta_R
    with pytest.raises(ValueError, match="rule"):
        read_nomograms(l, C, H, z, ce, 0.025, 750.0, rule="closest")


def test_reading_error_by_each_rule() -> None:
    """The dissertation's rule has the larger reading error on the same cohort (docs)."""
    cohort = synthetic_cohort()
    near = reading_errors(cohort, rule="nearest")
    interp = reading_errors(cohort)
    assert len(near) == len(interp) == 200
    assert near.mean() == pytest.approx(0.0663, abs=0.001)
    assert near.max() == pytest.approx(0.244, abs=0.002)
    assert interp.mean() < near.mean()


def test_rotation_hand_computed() -> None:
    from hipmodel.stress import pelvic_to_acetabular

    # β = 90°, γ = 0: Rx(90°) takes z to −y; components returned as (w_y, w_z, w_x)
    v = pelvic_to_acetabular([0.0, 0.0, 1.0], np.pi / 2, 0.0)
    np.testing.assert_allclose(v, [-1.0, 0.0, 0.0], atol=1e-15)
    # β = 0, γ = 90°: Rz takes x to y
    v = pelvic_to_acetabular([1.0, 0.0, 0.0], 0.0, np.pi / 2)
    np.testing.assert_allclose(v, [1.0, 0.0, 0.0], atol=1e-15)
    F = np.array([0.3, -0.2, -2.4])
    w = rz(GAMMA) @ rx(NORMAL_BETA) @ F
    np.testing.assert_allclose(pelvic_to_acetabular(F, NORMAL_BETA, GAMMA), w[[1, 2, 0]])


def test_constant_series_gives_the_single_force_result() -> None:
    F = np.array([-40.0, 10.0, -230.0])  # % BW
    series = np.tile(F, (7, 1))
    res = activity_stress(np.arange(7.0), series, r=0.027)
    for beta, o in ((NORMAL_BETA, res.normal), (DYSPLASTIC_BETA, res.dysplastic)):
        one = measured_force_stress(F / 100, beta, GAMMA, 0.027)
        assert o.valid.all()
        np.testing.assert_array_equal(o.p_max, np.full(7, float(one.p_max)))
        np.testing.assert_array_equal(o.pole_theta, np.full(7, float(one.theta_a)))
        # and by hand: the load −F in the acetabular frame, then §3.1
        w = rz(GAMMA) @ rx(beta) @ (-F / 100)
        la = w[[1, 2, 0]]
        tra = np.arctan2(np.hypot(la[0], la[1]), la[2])
        hand = acetabular_stress(np.linalg.norm(la), tra, np.arctan2(la[1], la[0]), 0.027)
        np.testing.assert_allclose(o.p_max, float(hand.p_max), rtol=1e-12)
        np.testing.assert_allclose(o.theta_ra, tra, rtol=1e-12)
    np.testing.assert_allclose(res.R_bw, np.linalg.norm(F) / 100)


def test_frontal_equivalence_of_the_acetabular_model() -> None:
    # a load along the axis gives Θ_a = 0 and p0 = 3R/(2πr²) — the §3.1 formula at ϑ_Ra=0
    s = acetabular_stress(1.0, 0.0, 0.0, 0.025)
    assert float(s.p_max) == pytest.approx(3 / (2 * np.pi * 0.025**2), rel=1e-12)
    f = contact_stress_frontal(1.0, np.radians(30), np.radians(60), 0.025)
    assert float(f.p_max) == pytest.approx(float(s.p_max), rel=1e-9)


def test_invalid_sample_marked_others_computed() -> None:
    t, F = synthetic_walking()
    F = F.copy()
    F[3] = np.nan
    F[5] = 0.0
    F[7] = [250.0, 0.0, 60.0]  # pulls the head out of the cup
    res = activity_stress(t, F)
    assert res.normal.reason[3] == "not_a_number"
    assert res.normal.reason[5] == "zero_force"
    assert res.normal.reason[7] == "force_outside_acetabulum"
    assert np.isnan(res.normal.p_max[[3, 5, 7]]).all()
    ok = np.ones(len(t), bool)
    ok[[3, 5, 7]] = False
    assert res.normal.valid[ok].all() and np.isfinite(res.normal.p_max[ok]).all()
    ref = activity_stress(t[ok], F[ok])
    np.testing.assert_array_equal(res.normal.p_max[ok], ref.normal.p_max)
    # dysplastic loads the rim more (§8: higher maxima)
    assert np.nanmax(res.dysplastic.p_max) > 2 * np.nanmax(res.normal.p_max)
