"""The one-hip float path of analyse_hip gives the same bits as the vectorised code, and
hands every invalid case to it for the explanation."""

import numpy as np
import pytest

from hipmodel import analyse_batch, analyse_hip
from hipmodel._scalar import contact_stress_frontal_scalar, resultant_force_scalar
from hipmodel.force import resultant_force
from hipmodel.stress import contact_stress_frontal
from hipmodel.validation import InputRangeError, ModelDomainError

MM, DEG = 1e-3, np.pi / 180

FORCE_FIELDS = ("R", "magnitude", "theta_R", "tensions", "muscle_forces")
STRESS_FIELDS = ("pole", "pole_theta", "pole_phi", "theta_a", "p0", "p_max",
                 "gradient_index", "functional_angle", "pole_in_weight_bearing_area")


def _population(n, seed):
    rng = np.random.default_rng(seed)
    # Wide ranges: dysplastic and normal hips, poles on both sides of the rim, and
    # pelvises the reduction model cannot balance.
    bounds = ((140, 240), (40, 90), (110, 170), (45, 95), (0, 40), (18, 32), (-10, 55))
    return [rng.uniform(lo, hi, n) * (DEG if k == 6 else MM)
            for k, (lo, hi) in enumerate(bounds)]


def test_float_path_equals_batch_bit_for_bit():
    pop = _population(3000, 7)
    batch = analyse_batch(*pop, engine="numpy")  # the bit-identical engine
    n_valid = 0
    for i in range(pop[0].size):
        hip = [float(v[i]) for v in pop]
        if not batch.valid[i]:
            with pytest.raises(ModelDomainError):
                analyse_hip(*hip)
            continue
        n_valid += 1
        one = analyse_hip(*hip)
        for f in FORCE_FIELDS:
            np.testing.assert_array_equal(getattr(one.force, f), getattr(batch.force, f)[i],
                                          err_msg=f)
        for f in STRESS_FIELDS:
            np.testing.assert_array_equal(getattr(one.stress, f),
                                          getattr(batch.stress, f)[i], err_msg=f)
    # The population covers valid and invalid hips and both sides of the rim.
    assert 1000 < n_valid < pop[0].size
    inside = batch.stress.pole_in_weight_bearing_area[batch.valid]
    assert inside.any() and not inside.all()


def test_float_path_equals_vectorised_functions_on_edge_cases():
    # ϑ_Ra = 0 (load on the acetabular axis), load medial of the axis, pole beyond the
    # rim, either side of the switch to the u = π − Θ_a form (ε = ϑCE + ϑR = 0.4 rad),
    # and just above the limit of the weight-bearing area (ϑ_F = 10° at ε ≈ 0.0582 rad).
    for theta_r, ce in ((0.4, np.pi / 2 - 0.4), (0.5, 1.2), (-0.3, 0.9), (0.25, -0.2 + 0.1),
                        (0.2, 0.2), (0.2, np.nextafter(0.2, 0.0)), (0.2, -0.2 + 0.0583),
                        (0.12, -0.12 + 0.06), (-0.2, 0.2 + 0.0583)):
        fast = contact_stress_frontal_scalar(2.5, theta_r, ce, 0.025)
        ref = contact_stress_frontal(2.5, theta_r, ce, 0.025)
        assert fast is not None
        for f in STRESS_FIELDS:
            np.testing.assert_array_equal(getattr(fast, f), getattr(ref, f), err_msg=f)
    # ϑ_Ra just below π/2 (the old edge cases): refused by both for the small area.
    for theta_r, ce in ((0.2 + 3e-9, -0.2), (0.2 + 1e-5, -0.2), (0.2, -0.2 + 0.058)):
        assert contact_stress_frontal_scalar(2.5, theta_r, ce, 0.025) is None
        with pytest.raises(ModelDomainError) as exc:
            contact_stress_frontal(2.5, theta_r, ce, 0.025)
        assert exc.value.reason == "weight_bearing_area_too_small"
    hip = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174)
    fast_force = resultant_force_scalar(*hip)
    assert fast_force is not None
    ref_force = resultant_force(*hip)
    for f in FORCE_FIELDS:
        np.testing.assert_array_equal(getattr(fast_force, f), getattr(ref_force, f))


def test_float_path_refuses_what_the_model_refuses():
    # Force beyond the rim: ϑCE + ϑR ≤ 0.
    assert contact_stress_frontal_scalar(2.5, 0.1, -0.2, 0.025) is None
    with pytest.raises(ModelDomainError) as exc:
        analyse_hip(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, -25 * DEG)
    assert exc.value.reason == "force_outside_acetabulum"
    with pytest.raises(InputRangeError) as rng_exc:
        analyse_hip(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, float("nan"))
    assert rng_exc.value.field == "ce_deg"


def test_zero_dimensional_arrays_take_the_vectorised_path_with_the_same_result():
    hip = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, 32 * DEG)
    a = analyse_hip(*hip)
    b = analyse_hip(*(np.asarray(v) for v in hip))
    assert float(a.stress.p_max) == float(b.stress.p_max)
    np.testing.assert_array_equal(a.R, b.R)
