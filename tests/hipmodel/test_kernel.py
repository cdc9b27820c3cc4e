"""The single-pass numpy kernel of analyse_batch (hipmodel._kernel, ``engine="numpy"``)
against the vectorised path before it (the public resultant_force and
contact_stress_frontal, block by block): the same bits in float64, valid masks and
refusal reasons identical; float32 within its stated error. The compiled engine is
checked against this one in test_jit.py."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hipmodel import analyse_batch
from hipmodel._kernel import FLOAT32_ATOL_ANGLE, FLOAT32_RTOL
from hipmodel.force import resultant_force
from hipmodel.stress import contact_stress_frontal
from hipmodel.validation import PARAMETERS, InputRangeError

NAMES = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")
DATA = Path(__file__).resolve().parents[1] / "data" / "published_cases.json"


def _vectorised(pop):
    """analyse_batch before the kernel: the public vectorised functions."""
    l, C, H, z, x, r, ce = pop
    force = resultant_force(l, C, H, z, x, strict=False)
    R = np.where(force.valid, force.magnitude, 1.0)
    stress = contact_stress_frontal(R, np.where(force.valid, force.theta_R, 0.1), ce, r,
                                    strict=False)
    # Without a force there is no stress (issue 24): not valid, NaN, the force's reason.
    nof = ~force.valid
    nan = {f: np.where(nof[..., None] if f == "pole" else nof, np.nan, getattr(stress, f))
           for f in ("pole", "pole_theta", "theta_a", "p0", "p_max", "gradient_index",
                     "functional_angle")}
    stress = replace(stress, **nan, valid=stress.valid & ~nof,
                     pole_phi=np.where(nof, 0.0, stress.pole_phi),
                     pole_in_weight_bearing_area=stress.pole_in_weight_bearing_area & ~nof,
                     reason=np.where(nof, "negative_group_tension", stress.reason))
    return force, stress


def _population(n, seed):
    """Uniform over the whole PARAMETERS range, plus hips at its edges."""
    rng = np.random.default_rng(seed)
    cols = []
    for name in NAMES:
        p = PARAMETERS[name]
        v = rng.uniform(p.minimum, p.maximum, n)
        edge = rng.random(n) < 0.1  # every tenth value at a bound
        v[edge] = np.where(rng.random(edge.sum()) < 0.5, p.minimum, p.maximum)
        cols.append(v * p.si_factor)
    return cols


def _assert_same(new, force, stress, exact=True):
    for part, ref in (("force", force), ("stress", stress)):
        got = getattr(new, part)
        for f in ref.__dataclass_fields__:
            a, b = getattr(got, f), getattr(ref, f)
            assert a.shape == b.shape and a.dtype == b.dtype, f
            if exact or a.dtype.kind != "f":
                np.testing.assert_array_equal(a, b, err_msg=f"{part}.{f}")
            else:
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=0, err_msg=f)


@pytest.mark.parametrize("workers", [1, 2])
def test_kernel_equals_vectorised_on_1e5_hips_over_the_input_ranges(workers):
    pop = _population(100_000, 14)
    new = analyse_batch(*pop, workers=workers, engine="numpy")
    force, stress = _vectorised(pop)
    _assert_same(new, force, stress)
    np.testing.assert_array_equal(new.valid, force.valid & stress.valid)
    # The population reaches every branch: refused forces, both refusal reasons, the
    # near-rim u form, poles beyond the rim and medial loads.
    reasons = set(np.unique(stress.reason[force.valid]))
    assert {"", "force_outside_acetabulum", "weight_bearing_area_too_small"} <= reasons
    assert not force.valid.all() and new.valid.mean() > 0.2
    ok = new.valid
    eps = pop[6] + new.force.theta_R
    assert (ok & (eps < 0.4)).any() and (ok & (eps >= 0.4)).any()
    assert (ok & ~new.stress.pole_in_weight_bearing_area).any()
    assert (ok & (eps > np.pi / 2)).any()


def test_kernel_equals_vectorised_on_published_cases_and_shapes():
    cases = json.loads(DATA.read_text())["force"]
    cols = [np.array([c[k] for c in cases]) * PARAMETERS[k].si_factor for k in NAMES[:5]]
    n = len(cases)
    pop = cols + [np.full(n, 0.0225), np.full(n, np.radians(32.0))]
    for k in range(1, 3):  # one hip per call (float path), and all at once
        sub = [c[:k] for c in pop]
        new = analyse_batch(*sub, engine="numpy")
        _assert_same(new, *_vectorised(sub))
    # Shapes broadcast as before.
    grid = [p[:, None] if i < 5 else np.array([[0.0225, 0.025]]) for i, p in enumerate(pop)]
    new = analyse_batch(*grid, engine="numpy")
    assert new.force.R.shape == (n, 2, 3) and new.stress.reason.shape == (n, 2)


def test_small_calls_with_invalid_hips_and_range_errors():
    pop = _population(6, 3)
    pop[6][:] = np.radians([-30, -5, 0.5, 2.0, 30, 70])  # refused and valid hips
    new = analyse_batch(*pop, engine="numpy")
    _assert_same(new, *_vectorised(pop))
    bad = [p.copy() for p in _population(50_000, 4)]
    bad[5][40_000] = 0.2  # r = 200 mm in the last block
    with pytest.raises(InputRangeError) as exc:
        analyse_batch(*bad, engine="numpy")
    with pytest.raises(InputRangeError) as ref:
        contact_stress_frontal(np.ones(50_000), 0.1, bad[6], bad[5])
    assert exc.value.field == "r_mm" and str(exc.value) == str(ref.value)
    bad[0][3] = np.nan
    with pytest.raises(InputRangeError) as exc:
        analyse_batch(*bad, engine="numpy")
    assert exc.value.field == "l_mm"


def test_float32_within_its_stated_error():
    pop = _population(100_000, 15)
    ref = analyse_batch(*pop, engine="numpy")
    f32 = analyse_batch(*pop, dtype=np.float32, engine="numpy")
    assert f32.stress.p_max.dtype == np.float32 and f32.force.R.dtype == np.float32
    same = f32.valid == ref.valid
    # Only hips within float32 round-off of a validity limit may be read differently.
    assert (~same).mean() < 1e-3
    both = ref.valid & f32.valid

    def err(part, f, scale=None):
        a = getattr(getattr(f32, part), f)[both].astype(float)
        b = getattr(getattr(ref, part), f)[both]
        return np.max(np.abs(a - b) / (np.abs(b) if scale is None else scale))

    for part, f in (("force", "magnitude"), ("stress", "p0"), ("stress", "p_max"),
                    ("stress", "functional_angle")):
        assert err(part, f) < FLOAT32_RTOL, f
    for part, f in (("force", "theta_R"), ("stress", "theta_a"), ("stress", "pole_theta")):
        assert err(part, f, 1.0) < FLOAT32_ATOL_ANGLE, f
    p0_r = (ref.stress.p0 / pop[5])[both]
    assert err("stress", "gradient_index", p0_r) < FLOAT32_RTOL
    sig = ref.force.tensions[both]
    assert err("force", "tensions", sig.max(axis=1, keepdims=True)) < FLOAT32_RTOL
    # The bounds are not loose: float32 is not float64.
    assert err("force", "magnitude") > 1e-9
    with pytest.raises(ValueError):
        analyse_batch(*pop, dtype=np.int32)
