"""Issue 24 item 4: no batch hip has a valid stress without a valid force, in either
engine (the kernels used to give the stress of a stand-in force |R| = 1 there)."""

import numpy as np
import pytest

from hipmodel import BATCH_REASONS, analyse_batch
from hipmodel.validation import PARAMETERS

NAMES = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")


def _random_hips(n: int, seed: int) -> list[np.ndarray]:
    """Uniform over every input's whole range [SI]."""
    rng = np.random.default_rng(seed)
    return [rng.uniform(PARAMETERS[k].minimum, PARAMETERS[k].maximum, n)
            * PARAMETERS[k].si_factor for k in NAMES]


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_no_valid_stress_with_an_invalid_force(engine, dtype):
    hips = _random_hips(20_000, 24)
    b = analyse_batch(*hips, engine=engine, dtype=dtype)
    no_force = ~b.force.valid
    # The population has such hips (negative muscle-group tension: R is NaN there).
    assert 50 < int(no_force.sum()) < 2_000
    assert np.isnan(b.force.magnitude[no_force]).all()
    assert not (b.stress.valid & no_force).any()
    assert not b.valid[no_force].any()
    # ... with the reduction model's reason and no number.
    assert set(b.stress.reason[no_force]) == {"negative_group_tension"}
    assert (b.stress.reason_code[no_force] == BATCH_REASONS.index("negative_group_tension")).all()
    for f in ("p_max", "p0", "gradient_index", "functional_angle", "pole_theta", "theta_a"):
        assert np.isnan(getattr(b.stress, f)[no_force]).all(), f
    assert np.isnan(b.stress.pole[no_force]).all()
    assert not b.stress.pole_in_weight_bearing_area[no_force].any()
    # Every hip that is valid has a finite stress, and the overall mask is the product.
    np.testing.assert_array_equal(b.valid, b.force.valid & b.stress.valid)
    assert np.isfinite(b.stress.p_max[b.valid]).all()
    assert b.valid.sum() > 5_000


def test_small_batches_take_the_same_rule():
    # Up to 8 hips go hip by hip, and fall back to the kernel for an invalid one.
    hips = _random_hips(20_000, 24)
    full = analyse_batch(*hips, engine="numpy")
    idx = np.flatnonzero(~full.force.valid)[:3]
    idx = np.concatenate([idx, np.flatnonzero(full.valid)[:3]])
    small = analyse_batch(*[h[idx] for h in hips], engine="numpy")
    np.testing.assert_array_equal(small.stress.valid, full.stress.valid[idx])
    np.testing.assert_array_equal(small.stress.reason, full.stress.reason[idx])
