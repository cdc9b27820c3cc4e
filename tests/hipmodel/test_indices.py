"""Clinical reading (hip-models.md §5)."""

import pytest

from hipmodel.indices import CARTILAGE_DAMAGE_THRESHOLD_PA, GRAVITY, classify


def test_damage_threshold_matches_spec_normalisation():
    # 2 MPa = 2912.5 m⁻² at 70 kg.
    assert CARTILAGE_DAMAGE_THRESHOLD_PA / (70 * GRAVITY) == pytest.approx(2912.5, rel=1e-4)


@pytest.mark.parametrize(
    ("ce", "gp", "pmax", "overall"),
    [
        (32.0, -4.2e4, 1.5e6, "normal"),
        (32.0, -4.2e4, 2.4e6, "at_risk"),
        (22.0, -1.0e4, None, "borderline"),
        (22.0, 2.0e4, None, "dysplastic"),  # pole outside the weight-bearing area
        (15.0, -1.0e4, None, "dysplastic"),
        (15.0, 2.0e5, 2.5e6, "at_risk"),
        (25.0, -1.0, None, "normal"),  # 25° is the lower end of normal
        (20.0, -1.0, None, "borderline"),
    ],
)
def test_overall_reading(ce, gp, pmax, overall):
    assert classify(ce, gp, pmax).overall == overall


def test_every_criterion_reports_value_and_rule():
    c = classify(18.0, 1.2e5, 2.1e6)
    names = [k.name for k in c.criteria]
    assert names == ["centre_edge_angle", "stress_gradient", "peak_stress"]
    by = {k.name: k for k in c.criteria}
    assert by["centre_edge_angle"].category == "dysplastic" and "20" in by["centre_edge_angle"].rule
    assert by["stress_gradient"].category == "dysplastic"
    assert by["peak_stress"].value == pytest.approx(2.1) and by["peak_stress"].unit == "MPa"
    assert "2 MPa" in by["peak_stress"].rule


def test_without_weight_no_peak_criterion():
    assert [k.name for k in classify(30.0, -1.0).criteria] == ["centre_edge_angle",
                                                               "stress_gradient"]
