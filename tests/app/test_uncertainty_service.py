"""The ``uncertainty`` block in the clinician's units (app.services.uncertainty)."""

from __future__ import annotations

import pytest

from app.services.uncertainty import SIGMA_KEYS, default_sigma, uncertainty_dict
from tests.conftest import HIP_A


def test_hip_a_block():
    u = uncertainty_dict(HIP_A)
    lo, hi = u["intervals"]["pmax_mpa"]
    assert lo < 2.46 < hi  # the published p_max of hip A at 70 kg
    assert u["probabilities"]["peak_stress"]["at_risk"] > 0.9 and u["robust"]
    assert 0 <= u["probabilities"]["peak_stress"]["at_risk"] <= 1
    assert sum(u["shares"].values()) == pytest.approx(1.0, abs=1e-12)
    assert set(u["shares"]) == set(u["sigma"]) == set(SIGMA_KEYS)
    assert u["sigma"] == pytest.approx(default_sigma())
    assert u["sigma"]["ce_deg"] == pytest.approx(3.1)
    assert uncertainty_dict(HIP_A) == u  # deterministic


def test_override_in_clinical_units_and_without_a_body_mass():
    narrow = uncertainty_dict(HIP_A, {"ce_deg": 1})
    wide = uncertainty_dict(HIP_A, {"ce_deg": 6})
    width = [u["intervals"]["pmax_mpa"][1] - u["intervals"]["pmax_mpa"][0]
             for u in (narrow, wide)]
    assert width[1] > width[0] and wide["sigma"]["ce_deg"] == 6
    light = {k: v for k, v in HIP_A.items() if k != "weight_kg"}
    u = uncertainty_dict(light)
    assert "pmax_mpa" not in u["intervals"] and "weight_kg" not in u["shares"]
    assert u["intervals"]["pmax_bw"][0] < 3595 < u["intervals"]["pmax_bw"][1]


@pytest.mark.parametrize(("sigma", "message"), [
    ({"theta_ce": 1.0}, "uncertainty.sigma.theta_ce: unknown input"),
    ({"r_mm": -1.0}, "uncertainty.sigma.r_mm must be a finite number"),
    ({"ce_deg": float("inf")}, "uncertainty.sigma.ce_deg must be a finite number"),
])
def test_bad_sigma_names_the_field(sigma, message):
    with pytest.raises(ValueError, match=message):
        uncertainty_dict(HIP_A, sigma)
