"""Reduction model (hip-models.md §2) against the published values and its invariants."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from hipmodel.force import LEG_WEIGHT_FRACTION, _geometry, resultant_force
from hipmodel.muscles import MUSCLE_SETS
from hipmodel.validation import InputRangeError, ModelDomainError
from tests.hipmodel.conftest import cases

MM = 1e-3


@pytest.mark.parametrize("case", cases("force"))
def test_published_force(case):
    # Iglič et al. 1993 (reference pelvis) and Daniel 2004 Tab. 5.5 (hip A).
    res = resultant_force(*(case[k] * MM for k in ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")))
    assert_allclose(res.magnitude, case["R_bw"], rtol=0.01)
    assert abs(np.degrees(res.theta_R) - case["theta_R_deg"]) < 0.1
    assert res.valid and np.all(res.tensions > 0)


def test_reference_pelvis_three_decimals():
    res = resultant_force(0.169, 0.0585, 0.1352, 0.071, 0.0265)
    assert round(float(res.magnitude), 3) == 2.348
    assert round(float(np.degrees(res.theta_R)), 2) == 9.13


def _balance(l, C, H, z, x):
    """Force and moment residuals of the pelvis in equilibrium, recomputed from the
    muscle forces the model reports (W_B = 1)."""
    res = resultant_force(l, C, H, z, x)
    pel, fem = _geometry(*(np.atleast_1d(np.asarray(v, float)) for v in (l, C, H, z, x)))
    pel = np.stack(np.broadcast_arrays(*pel), -1)[:, 0]  # (9, 3)
    fem = np.stack(np.broadcast_arrays(*fem), -1)[:, 0]
    e = (fem - pel) / np.linalg.norm(fem - pel, axis=-1, keepdims=True)
    F = res.muscle_forces[:, None] * e
    w = 1 - LEG_WEIGHT_FRACTION
    a = (0.5 * l - LEG_WEIGHT_FRACTION * 0.24 * l) / w
    W = np.array([w, 0, 0])
    force = F.sum(axis=0) - res.R + W
    moment = np.cross(pel, F).sum(axis=0) + np.cross([0, 0, a], W)
    return force, moment


@settings(max_examples=60, deadline=None)
@given(
    l=st.floats(150, 230), C=st.floats(40, 80), H=st.floats(110, 170), z=st.floats(50, 90),
    x=st.floats(5, 40),
)
def test_force_balance_closes(l, C, H, z, x):
    try:
        force, moment = _balance(l * MM, C * MM, H * MM, z * MM, x * MM)
    except ModelDomainError:
        return  # outside the model: nothing to balance
    assert np.max(np.abs(force)) < 1e-9
    assert np.max(np.abs(moment)) < 1e-9


def test_batched_equals_scalar_exactly():
    rng = np.random.default_rng(1)
    n = 200
    p = [rng.uniform(lo, hi, n) * MM for lo, hi in
         ((160, 220), (50, 70), (125, 150), (55, 80), (10, 30))]
    batch = resultant_force(*p, strict=False, chunk=64)
    for i in range(0, n, 37):
        one = resultant_force(*(v[i] for v in p), strict=False)
        np.testing.assert_array_equal(one.R, batch.R[i])
        np.testing.assert_array_equal(one.tensions, batch.tensions[i])


def test_broadcasting_shapes():
    l = np.linspace(0.15, 0.22, 5)[:, None]
    z = np.linspace(0.05, 0.08, 3)[None, :]
    res = resultant_force(l, 0.0585, 0.1352, z, 0.0265)
    assert res.R.shape == (5, 3, 3)
    assert res.magnitude.shape == (5, 3)
    assert res.muscle_forces.shape == (5, 3, 9)


def test_wider_pelvis_raises_load():
    # A larger interhip distance lengthens the lever arm of the body weight (Iglič 1993).
    res = resultant_force(np.array([0.16, 0.18, 0.20]), 0.0585, 0.1352, 0.071, 0.0265)
    assert np.all(np.diff(res.magnitude) > 0)


def test_muscle_forces_follow_groups():
    res = resultant_force(0.169, 0.0585, 0.1352, 0.071, 0.0265)
    nine = MUSCLE_SETS["9"]
    # F_i = σ_g A_i: muscles of one group share the stress.
    stress = res.muscle_forces / nine.pcsa
    groups = np.array(nine.groups)
    for g, sigma in zip("abg", res.tensions, strict=True):
        assert_allclose(stress[groups == g], sigma, rtol=1e-12)


def test_negative_tension_is_a_domain_error():
    # Narrow, tall pelvis with the trochanter point low and close to the head: the
    # groups cannot balance the body weight with non-negative tensions.
    bad = (0.169, 0.020, 0.220, 0.020, 0.060)
    with pytest.raises(ModelDomainError, match="outside the reduction model") as info:
        resultant_force(*bad)
    assert info.value.reason == "negative_group_tension"
    res = resultant_force([0.169, 0.169], [0.0585, 0.020], [0.1352, 0.220], [0.071, 0.020],
                          [0.0265, 0.060], strict=False)
    assert res.valid.tolist() == [True, False]
    assert np.isnan(res.magnitude[1]) and np.isfinite(res.magnitude[0])


@pytest.mark.parametrize(
    ("args", "field", "pattern"),
    [
        ((1.69, 0.0585, 0.1352, 0.071, 0.0265), "l_mm", r"l_mm .*100 and 300 mm; 1690 mm"),
        ((0.169, 0.0, 0.1352, 0.071, 0.0265), "c_mm", r"c_mm .*20 and 120 mm"),
        ((0.169, 0.0585, np.nan, 0.071, 0.0265), "h_mm", r"h_mm .*80 and 220 mm; nan"),
        ((0.169, 0.0585, 0.1352, 0.5, 0.0265), "z_mm", r"z_mm .*20 and 120 mm"),
        ((0.169, 0.0585, 0.1352, 0.071, 0.1), "x_mm", r"x_mm .*-40 and 60 mm"),
    ],
)
def test_out_of_range_inputs_name_field_unit_range(args, field, pattern):
    with pytest.raises(InputRangeError, match=pattern) as info:
        resultant_force(*args)
    assert info.value.field == field
