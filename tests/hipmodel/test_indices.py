"""Clinical reading (hip-models.md §5): always three criteria, the threshold named, the
hip read as it is (with a necrosis, the necrotic head)."""

import numpy as np
import pytest

from hipmodel import NecroticCap, analyse_hip
from hipmodel.indices import (
    CARTILAGE_DAMAGE_THRESHOLD_PA,
    CRITERIA,
    GRAVITY,
    PEAK_STRESS_THRESHOLD_BW,
    classify,
    read_hip,
)

W70 = 70 * GRAVITY
HIP_A = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, np.radians(32.0))
CAP_A = NecroticCap(np.radians(4.0), np.pi, np.radians(28.0))


def test_damage_threshold_matches_spec_normalisation():
    # 2 MPa = 2912.5 m⁻² at 70 kg.
    assert CARTILAGE_DAMAGE_THRESHOLD_PA / W70 == pytest.approx(PEAK_STRESS_THRESHOLD_BW,
                                                                rel=1e-4)


@pytest.mark.parametrize(
    ("ce", "gp", "pmax_bw", "weight", "overall"),
    [
        (32.0, -4.2e4, 2000.0, W70, "normal"),  # 1.37 MPa
        (32.0, -4.2e4, 3500.0, W70, "at_risk"),  # 2.40 MPa
        (32.0, -4.2e4, 3500.0, None, "at_risk"),  # 3500 > 2912.5 m⁻²
        (32.0, -4.2e4, 2500.0, 100 * GRAVITY, "at_risk"),  # 2.45 MPa: own weight counts
        (32.0, -4.2e4, 2500.0, None, "normal"),
        (22.0, -1.0e4, 2500.0, None, "borderline"),
        (22.0, 2.0e4, 2500.0, None, "dysplastic"),  # pole outside the weight-bearing area
        (15.0, -1.0e4, 2500.0, None, "dysplastic"),
        (15.0, 2.0e5, 3700.0, W70, "at_risk"),
        (25.0, -1.0, 2500.0, None, "normal"),  # 25° is the lower end of normal
        (20.0, -1.0, 2500.0, None, "borderline"),
        (32.0, -1.0, PEAK_STRESS_THRESHOLD_BW, None, "normal"),  # "above" is strict
    ],
)
def test_overall_reading(ce, gp, pmax_bw, weight, overall):
    c = classify(ce, gp, pmax_bw, weight)
    assert c.overall == overall and c.complete and c.basis == "intact"


@pytest.mark.parametrize("weight", [None, W70])
def test_three_criteria_always_with_their_threshold(weight):
    c = classify(18.0, 1.2e5, 3100.0, weight)
    assert tuple(k.name for k in c.criteria) == CRITERIA
    by = {k.name: k for k in c.criteria}
    ce = by["centre_edge_angle"]
    assert ce.category == "dysplastic" and ce.threshold == 20
    assert by["stress_gradient"].category == "dysplastic"
    peak = by["peak_stress"]
    assert peak.category == "at_risk"
    if weight is None:
        assert (peak.basis, peak.unit, peak.threshold) == ("normalised", "m^-2", 2912.5)
        assert peak.value == 3100.0
        assert "no body mass" in peak.rule and "2912.5" in peak.explanation
    else:
        assert (peak.basis, peak.unit, peak.threshold) == ("absolute", "MPa", 2.0)
        assert peak.value == pytest.approx(3100.0 * W70 / 1e6)
        assert "70 kg" in peak.explanation
    for k in c.criteria:  # one sentence with a source each
        assert k.explanation.endswith(".") and ("19" in k.explanation or "20" in k.explanation)


def test_not_evaluated_criteria_make_the_reading_incomplete():
    c = classify(15.0, None, None, W70, basis="necrosis", reason="cap beyond the rim")
    assert c.overall == "incomplete" and not c.complete
    assert c.evaluated_overall == "dysplastic"  # from ϑCE, still reported
    by = {k.name: k for k in c.criteria}
    assert by["centre_edge_angle"].evaluated
    for name in ("stress_gradient", "peak_stress"):
        assert by[name].category == "not_evaluated" and by[name].value is None
        assert by[name].reason == "cap beyond the rim"


def test_hip_a_reads_the_same_with_and_without_body_mass():
    with_mass = analyse_hip(*HIP_A, body_mass=70.0).classification
    without = analyse_hip(*HIP_A).classification
    assert with_mass.overall == without.overall == "at_risk"
    peak_w = {k.name: k for k in with_mass.criteria}["peak_stress"]
    peak_n = {k.name: k for k in without.criteria}["peak_stress"]
    assert peak_w.basis == "absolute" and peak_w.value == pytest.approx(2.46, abs=0.01)
    assert peak_n.basis == "normalised" and peak_n.value == pytest.approx(3582, abs=1)


def test_necrosis_reads_the_necrotic_head():
    a = analyse_hip(*HIP_A, body_mass=70.0, cap=CAP_A)
    assert a.classification.basis == "necrosis"
    peak = {k.name: k for k in a.classification.criteria}["peak_stress"]
    assert peak.value == pytest.approx(float(a.necrosis.stress.p_max) * W70 / 1e6)
    # The model chain's R/W_B 2.772 (published 2.78) gives 7781 m⁻² (Tab. 5.5: 7814).
    assert peak.value == pytest.approx(7814 * W70 / 1e6, rel=6e-3)
    assert peak.value == pytest.approx(5.34, abs=0.01)
    intact = a.classification_intact
    assert intact is not None and intact.basis == "intact"
    assert {k.name: k for k in intact.criteria}["peak_stress"].value == pytest.approx(
        2.46, abs=0.01)
    assert analyse_hip(*HIP_A).classification_intact is None


def test_necrosis_outside_its_validity_is_said_not_replaced_by_the_intact_reading():
    cap = NecroticCap(np.radians(20.0), np.pi, np.radians(25.0))  # beyond the lateral rim
    a = analyse_hip(*HIP_A, body_mass=70.0, cap=cap)
    assert not a.necrosis.valid
    c = a.classification
    assert c.basis == "necrosis" and c.overall == "incomplete"
    reasons = [k.reason for k in c.criteria if not k.evaluated]
    assert len(reasons) == 2 and all("necrotic head could not be evaluated" in r
                                     for r in reasons)
    assert a.classification_intact.overall == "at_risk"


def test_read_hip_without_necrosis_is_the_intact_reading():
    reading, intact = read_hip(32.0, -4e4, 3000.0)
    assert intact is None and reading.basis == "intact" and reading.overall == "at_risk"
