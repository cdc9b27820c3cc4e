"""Issue 19 items 3 and 4 in the library: a hip the contact-stress model cannot describe
gets its force and an incomplete reading with the reason in plain words (strict=False);
the graded reading (every flag, the value against its threshold, the normal range) from
the one registry of thresholds, RULES."""

import math

import numpy as np
import pytest

from hipmodel import NecroticCap, analyse_force, analyse_hip
from hipmodel.indices import (
    CARTILAGE_DAMAGE_THRESHOLD_PA,
    CE_BORDERLINE_DEG,
    CE_DYSPLASTIC_DEG,
    GRAVITY,
    PEAK_STRESS_THRESHOLD_BW,
    RULES,
    classify,
)
from hipmodel.validation import ModelDomainError

DEG = math.pi / 180
HIP_A = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225)  # Daniel 2004, Tab. 5.5


@pytest.mark.parametrize(("ce", "reason", "words"), [
    (-10.0, "force_outside_acetabulum", "at or beyond the lateral rim"),
    (-6.0, "weight_bearing_area_too_small", "ϑ_F = 4.00°, the model needs at least 10°"),
])
def test_hip_beyond_the_stress_model_gets_force_and_an_incomplete_reading(ce, reason, words):
    with pytest.raises(ModelDomainError):  # strict (the default) refuses, as before
        analyse_hip(*HIP_A, ce * DEG, body_mass=70.0)
    a = analyse_hip(*HIP_A, ce * DEG, body_mass=70.0, strict=False)
    assert float(a.force.magnitude) == pytest.approx(2.772, abs=0.001)
    assert not a.stress_valid and str(a.stress.reason) == reason
    assert np.isnan(a.stress.p_max) and np.isnan(a.stress.gradient_index)
    assert a.stress_message is not None and words in a.stress_message
    assert "outside the" not in a.stress_message  # plain words, not the model's code
    c = a.classification
    assert c.overall == "incomplete" and not c.complete
    assert c.evaluated_overall == "dysplastic" and c.flags == ["dysplastic"]
    assert c.headline == "dysplastic — peak stress and stress gradient not evaluable"
    crit = {k.name: k for k in c.criteria}
    assert crit["centre_edge_angle"].category == "dysplastic"
    for name in ("peak_stress", "stress_gradient"):
        assert crit[name].value is None and crit[name].reason == a.stress_message
    # The same answer from a given force, and through the vectorised path (arrays).
    f = analyse_force(float(a.force.magnitude), float(a.force.theta_R), HIP_A[5], ce * DEG,
                      body_mass=70.0, strict=False)
    assert f.classification.headline == c.headline and not f.stress_valid
    v = analyse_hip(*(np.float64(x) for x in HIP_A), np.float64(ce * DEG), strict=False)
    assert v.classification.overall == "incomplete" and not v.stress_valid


def test_necrosis_of_a_hip_without_stress_is_not_evaluated_with_the_reason():
    a = analyse_hip(*HIP_A, -10 * DEG, body_mass=70.0, strict=False,
                    cap=NecroticCap(4 * DEG, math.pi, 28 * DEG))
    assert a.necrosis is not None and not a.necrosis.valid
    assert a.necrosis.message == a.stress_message
    assert a.classification.basis == "necrosis" and a.classification.overall == "incomplete"
    assert a.classification_intact is not None
    assert a.classification_intact.headline.startswith("dysplastic — peak stress")


def test_a_hip_without_force_is_refused_either_way():
    with pytest.raises(ModelDomainError) as exc:
        analyse_hip(0.250, 0.056, 0.186, 0.025, 0.055, 0.0225, 32 * DEG, strict=False)
    assert exc.value.reason == "negative_group_tension"


def test_hip_a_reads_the_same_strict_or_not():
    strict = analyse_hip(*HIP_A, 32 * DEG, body_mass=70.0)
    loose = analyse_hip(*HIP_A, 32 * DEG, body_mass=70.0, strict=False)
    assert float(strict.stress.p_max) == float(loose.stress.p_max)
    assert loose.stress_message is None and loose.classification.complete


def test_graded_reading_every_flag_and_the_value_against_its_threshold():
    w = 70 * GRAVITY
    pmax_bw = 5.34e6 / w  # 5.34 MPa at 70 kg (hip A with its necrotic cap)
    c = classify(15.0, 1.0e5, pmax_bw, w)
    assert c.overall == "at_risk"  # the worst, as before
    assert c.flags == ["at_risk", "dysplastic"] and c.headline == "at risk · dysplastic"
    peak = next(k for k in c.criteria if k.name == "peak_stress")
    assert peak.ratio == pytest.approx(5.34 / 2.0) and peak.normal_range == "p_max ≤ 2 MPa"
    ce = next(k for k in c.criteria if k.name == "centre_edge_angle")
    assert ce.margin == pytest.approx(15.0 - CE_DYSPLASTIC_DEG) and ce.ratio is None
    assert classify(32.0, -1.0, 1.0).headline == "normal"
    assert classify(22.0, -1.0, 1.0).flags == ["borderline"]


def test_one_registry_of_thresholds_and_normal_ranges():
    assert RULES["centre_edge_angle"].threshold == CE_DYSPLASTIC_DEG
    assert RULES["centre_edge_angle"].normal_range == f"ϑCE ≥ {CE_BORDERLINE_DEG:g}°"
    assert RULES["peak_stress"].threshold == CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6
    assert RULES["peak_stress_normalised"].threshold == PEAK_STRESS_THRESHOLD_BW
    assert RULES["stress_gradient"].bound == "≤ 0"
    # The reading applies exactly these thresholds, in both forms of the peak criterion.
    for w, rule in ((None, RULES["peak_stress_normalised"]), (70 * GRAVITY,
                                                               RULES["peak_stress"])):
        k = next(k for k in classify(32.0, -1.0, 3000.0, w).criteria
                 if k.name == "peak_stress")
        assert k.threshold == rule.threshold and k.normal_range == rule.normal_range
