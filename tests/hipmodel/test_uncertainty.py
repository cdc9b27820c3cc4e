"""Propagation of the measurement uncertainty (hipmodel.uncertainty).

Oracles: the published hip A (Daniel 2004, Tab. 5.5), the point result of analyse_hip
when every uncertainty is zero, and the first-order (linear) propagation where it is
exact enough: p ∝ 1/r² for the head radius, and a common magnification that leaves
R/W_B and ϑR unchanged and scales p/W_B by 1/s².
"""

from __future__ import annotations

import numpy as np
import pytest

from hipmodel.analysis import analyse_hip
from hipmodel.indices import classify
from hipmodel.uncertainty import DEFAULT_SIGMA, INPUTS, propagate
from hipmodel.validation import InputRangeError

DEG = np.pi / 180
HIP_A = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, 32.0 * DEG)
ZERO = dict.fromkeys(INPUTS, 0.0)


def test_hip_a_interval_holds_the_published_peak_and_is_deterministic():
    u = propagate(*HIP_A, body_mass=70.0)
    lo, hi = u.intervals["pmax_pa"]
    assert lo < 2.46e6 < hi  # published 3595 m⁻² × 70 kg × g
    lo, hi = u.intervals["pmax_bw"]
    assert lo < 3595 < hi
    assert u.intervals["R_bw"][0] < 2.78 < u.intervals["R_bw"][1]
    assert sum(u.shares.values()) == pytest.approx(1.0, abs=1e-12)
    assert all(v >= 0 for v in u.shares.values())
    for probs in u.probabilities.values():
        assert sum(probs.values()) == pytest.approx(1.0, abs=1e-12)
    assert sum(u.overall.values()) == pytest.approx(1.0, abs=1e-12)
    again = propagate(*HIP_A, body_mass=70.0)
    assert again == u  # the same request gives the same numbers, bit for bit


def test_zero_uncertainty_is_the_point_result():
    u = propagate(*HIP_A, body_mass=70.0, sigma=ZERO, n=200)
    hip = analyse_hip(*HIP_A, body_mass=70.0)
    lo, hi = u.intervals["pmax_bw"]
    assert lo == hi == pytest.approx(float(hip.stress.p_max), rel=1e-12)
    cls = classify(32.0, float(hip.stress.gradient_index), float(hip.stress.p_max),
                   70.0 * 9.81)
    for c in cls.criteria:
        assert u.probabilities[c.name][c.category] == 1.0
    assert u.overall[cls.overall] == 1.0
    assert set(u.shares.values()) == {0.0}


def test_wider_ce_uncertainty_widens_the_interval():
    narrow = propagate(*HIP_A, body_mass=70.0, sigma={"theta_ce": 1 * DEG})
    wide = propagate(*HIP_A, body_mass=70.0, sigma={"theta_ce": 6 * DEG})
    w = [u.intervals["pmax_pa"][1] - u.intervals["pmax_pa"][0] for u in (narrow, wide)]
    assert w[1] > w[0]
    assert wide.shares["theta_ce"] > narrow.shares["theta_ce"]


def test_radius_alone_matches_the_linear_propagation():
    # p ∝ 1/r²: relative SD of p = 2 σ_r / r to first order
    sr = 0.1e-3
    u = propagate(*HIP_A, sigma={**ZERO, "r": sr}, n=20000)
    p = float(analyse_hip(*HIP_A).stress.p_max)
    lo, hi = u.intervals["pmax_bw"]
    half = (hi - lo) / 2 / p
    assert half == pytest.approx(1.96 * 2 * sr / HIP_A[5], rel=0.05)
    assert u.shares["r"] == pytest.approx(1.0)


def _elasticity(scale_of: int | None, name: str, h: float = 1e-4) -> float:
    """d ln(result) / d ln(s) by central differences: s scales the input ``scale_of``
    (an index into HIP_A), or every length when None (the magnification)."""
    def at(s: float) -> float:
        v = [a * s if (scale_of is None and i < 6) or i == scale_of else a
             for i, a in enumerate(HIP_A)]
        hip = analyse_hip(*v)
        return float(hip.stress.p_max if name == "p" else hip.force.magnitude)
    return (np.log(at(1 + h)) - np.log(at(1 - h))) / (np.log(1 + h) - np.log(1 - h))


def test_magnification_matches_the_linear_propagation():
    # A common scale of every length: R/W_B barely moves (the model's own femur length
    # and centre of mass are not scaled), p/W_B goes nearly as 1/s².
    sm = 0.02
    u = propagate(*HIP_A, sigma={**ZERO, "magnification": sm}, n=20000)
    hip = analyse_hip(*HIP_A)
    for name, value, key in (("p", float(hip.stress.p_max), "pmax_bw"),
                             ("R", float(hip.force.magnitude), "R_bw")):
        lo, hi = u.intervals[key]
        expected = 1.96 * sm * abs(_elasticity(None, name))
        assert (hi - lo) / 2 / value == pytest.approx(expected, rel=0.05), name
    assert abs(_elasticity(None, "R")) < 0.2 < 1.8 < abs(_elasticity(None, "p"))


def test_beyond_the_stress_model_most_samples_are_not_evaluable():
    ce = -10 * DEG
    u = propagate(*HIP_A[:6], ce, body_mass=70.0)
    assert u.not_evaluable > 0.5
    assert u.probabilities["centre_edge_angle"]["dysplastic"] == 1.0
    assert u.probabilities["peak_stress"]["not_evaluated"] == pytest.approx(u.not_evaluable)


def test_bad_uncertainties_and_inputs_are_refused():
    with pytest.raises(ValueError, match="unknown input"):
        propagate(*HIP_A, sigma={"ce_deg": 1.0})
    with pytest.raises(ValueError, match="finite number"):
        propagate(*HIP_A, sigma={"r": -1e-3})
    with pytest.raises(ValueError, match="finite number"):
        propagate(*HIP_A, sigma={"r": float("nan")})
    with pytest.raises(ValueError, match="100 samples"):
        propagate(*HIP_A, n=10)
    with pytest.raises(InputRangeError):
        propagate(0.5, *HIP_A[1:])
    with pytest.raises(ValueError, match="physiological ranges"):
        propagate(*HIP_A, sigma={"r": 1.0})


def test_defaults_cover_every_input():
    assert set(DEFAULT_SIGMA) == set(INPUTS)
