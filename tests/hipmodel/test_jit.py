"""The compiled kernel of analyse_batch (hipmodel._jit, numba) against the numpy kernel
(hipmodel._kernel, bit-identical to the public vectorised functions and kept as the
fallback): float64 within 1e-12, validity and reasons identical; float32 the float64
results rounded once; the reason codes give the texts of the vectorised code."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hipmodel import BATCH_REASONS, _jit, analyse_batch
from hipmodel._jit import kernel
from hipmodel.force import resultant_force
from hipmodel.stress import contact_stress_frontal
from hipmodel.validation import PARAMETERS, InputRangeError

from .test_kernel import NAMES, _population

DATA = Path(__file__).resolve().parents[1] / "data" / "published_cases.json"
ROOT = Path(__file__).resolve().parents[2]
#: Bound of the float64 difference between the engines, relative to the scale of each
#: quantity: itself, or 1 rad (angles, unit vectors), or p0/r (G_p, which crosses 0).
TOL = 1e-12
ANGLES = ("theta_R", "pole", "pole_theta", "pole_phi", "theta_a", "functional_angle")


def _max_error(jit, ref, r):
    """The largest scaled difference of every float field, and the list of non-float
    fields that differ."""
    errors, unequal = {}, []
    for part in ("force", "stress"):
        a_part, b_part = getattr(jit, part), getattr(ref, part)
        for f in b_part.__dataclass_fields__:
            a, b = getattr(a_part, f), getattr(b_part, f)
            assert a.shape == b.shape and a.dtype == b.dtype, f
            if a.dtype.kind != "f":
                if not np.array_equal(a, b):
                    unequal.append(f)
                continue
            assert np.array_equal(np.isnan(a), np.isnan(b)), f
            scale = np.abs(b)
            if f in ANGLES:
                scale = np.maximum(scale, 1.0)
            elif f == "gradient_index":
                scale = np.maximum(scale, np.abs(b_part.p0) / r)
            ok = ~np.isnan(b)
            errors[f"{part}.{f}"] = float(np.max(np.abs(a - b)[ok] / scale[ok], initial=0))
    return errors, unequal


@pytest.mark.parametrize("workers", [1, 2])
def test_numba_equals_numpy_kernel_on_1e5_hips_over_the_input_ranges(workers, monkeypatch):
    compiled = kernel()
    assert compiled is not None  # numba is a dependency: the compiled engine runs
    # Not a path compared with itself: every hip of the numba engine goes through the
    # compiled function, and none of the numpy engine's. (Whether their last bits differ
    # depends on the machine: numpy's SIMD sin/cos/atan2 or the C library's.)
    done: list[int] = []

    def counted(*args):  # (7 inputs, bounds, start, stop, tolerance, outputs...)
        done.append(args[9] - args[8])
        return compiled(*args)

    monkeypatch.setitem(_jit._compiled, "hips", counted)
    pop = _population(100_000, 14)  # every tenth value at a range bound
    jit = analyse_batch(*pop, workers=workers, engine="numba")
    assert sum(done) == 100_000 and len(done) >= workers
    done.clear()
    ref = analyse_batch(*pop, engine="numpy")
    assert done == []
    errors, unequal = _max_error(jit, ref, pop[5])
    assert not unequal and max(errors.values()) < TOL, (unequal, errors)
    np.testing.assert_array_equal(jit.valid, ref.valid)
    # The population reaches every branch (see test_kernel): both refusal reasons.
    assert set(np.unique(jit.stress.reason_code)) == {0, 1, 2, 3}
    # The default engine is the compiled one.
    default = analyse_batch(*pop[:7], workers=workers)
    np.testing.assert_array_equal(default.stress.p_max, jit.stress.p_max)


def test_numba_equals_numpy_kernel_on_published_cases():
    data = json.loads(DATA.read_text())
    hips = [{**c, "r_mm": 22.5, "ce_deg": 32.0} for c in data["force"]] + data["chain"]
    ce_grid = [-10.0, 0.0, 5.0, 18.0, 32.0, 45.0, 60.0]  # dysplastic to deep, refused too
    rows = [{**h, "ce_deg": ce} for h in hips for ce in ce_grid] + hips
    pop = [np.array([h[k] for h in rows]) * PARAMETERS[k].si_factor for k in NAMES]
    for k in (1, len(rows)):  # one hip per call, and all at once
        sub = [p[:k] for p in pop]
        errors, unequal = _max_error(analyse_batch(*sub, engine="numba"),
                                     analyse_batch(*sub, engine="numpy"), sub[5])
        assert not unequal and max(errors.values()) < TOL, (unequal, errors)
    hip_a = analyse_batch(*[p[-1:] for p in pop], engine="numba")
    assert abs(np.degrees(hip_a.stress.pole_theta[0]) - 16.62) < 0.1  # Tab. 5.5
    # Shapes broadcast as with the numpy engine.
    grid = [p[:, None] if i < 5 else np.array([[0.0225, 0.025]]) for i, p in enumerate(pop)]
    grid[6] = np.radians(32.0)
    a, b = analyse_batch(*grid, engine="numba"), analyse_batch(*grid, engine="numpy")
    assert a.force.R.shape == b.force.R.shape == (len(rows), 2, 3)
    assert a.stress.reason.shape == b.stress.reason.shape == (len(rows), 2)


def test_reason_codes_give_the_texts_of_the_vectorised_code():
    pop = _population(20_000, 16)
    l, C, H, z, x, r, ce = pop
    force = resultant_force(l, C, H, z, x, strict=False)
    stress = contact_stress_frontal(np.where(force.valid, force.magnitude, 1.0),
                                    np.where(force.valid, force.theta_R, 0.1), ce, r,
                                    strict=False)
    assert BATCH_REASONS == ("", "force_outside_acetabulum", "weight_bearing_area_too_small",
                             "negative_group_tension")
    # Without a force there is no stress: the reason is the reduction model's.
    expected = np.where(force.valid, stress.reason, "negative_group_tension")
    for engine in ("numba", "numpy"):
        b = analyse_batch(*pop, engine=engine)
        assert b.stress.reason_code.dtype == np.uint8
        reason = b.stress.reason
        assert reason.dtype == stress.reason.dtype  # <U29, as before
        np.testing.assert_array_equal(reason, expected)
        assert set(np.unique(reason)) == set(BATCH_REASONS)


def test_numba_float32_is_the_float64_result_rounded_once():
    pop = _population(50_000, 15)
    f64 = analyse_batch(*pop, engine="numba")
    f32 = analyse_batch(*pop, engine="numba", dtype=np.float32)
    np.testing.assert_array_equal(f32.valid, f64.valid)  # validity decided in float64
    for part in ("force", "stress"):
        for f in f64.__getattribute__(part).__dataclass_fields__:
            a, b = getattr(getattr(f32, part), f), getattr(getattr(f64, part), f)
            if b.dtype.kind == "f":
                assert a.dtype == np.float32
                np.testing.assert_array_equal(a, b.astype(np.float32), err_msg=f)
                ok = np.isfinite(b) & (np.abs(b) > 1e-30)
                rel = np.abs(a[ok].astype(float) - b[ok]) / np.abs(b[ok])
                assert rel.max() <= 2.0**-24, f  # the stated error: one rounding
            else:
                np.testing.assert_array_equal(a, b, err_msg=f)


def test_range_errors_as_with_the_numpy_engine():
    bad = [p.copy() for p in _population(120_000, 4)]
    bad[5][100_000] = 0.2  # r = 200 mm in the second thread's half
    for workers in (1, 2):
        with pytest.raises(InputRangeError) as exc:
            analyse_batch(*bad, engine="numba", workers=workers)
        with pytest.raises(InputRangeError) as ref:
            analyse_batch(*bad, engine="numpy")
        assert exc.value.field == "r_mm" and str(exc.value) == str(ref.value)
    one = [p[:1].copy() for p in bad]
    one[0][0] = np.nan
    with pytest.raises(InputRangeError) as exc:
        analyse_batch(*one, engine="numba")
    assert exc.value.field == "l_mm"
    empty = analyse_batch(*[p[:0] for p in bad], engine="numba")
    assert empty.valid.shape == (0,) and empty.stress.reason.shape == (0,)
    with pytest.raises(ValueError, match="engine"):
        analyse_batch(*bad, engine="fortran")


def test_without_numba_the_numpy_kernel_runs():
    code = ("import numpy as np; from hipmodel import analyse_batch; "
            "from hipmodel._jit import kernel; "
            "b = analyse_batch(*[np.array([v]) for v in "
            "(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, 0.5585)]); "
            "print(kernel() is None, 'numba' in __import__('sys').modules, "
            "round(float(b.force.magnitude[0]), 2))")
    env = {**os.environ, "HIPSTRESS_NUMBA": "0", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, check=True, cwd=ROOT).stdout.split()
    assert out == ["True", "False", "2.77"]
    forced = subprocess.run([sys.executable, "-c", code.replace(
        "b = analyse_batch(", "b = analyse_batch(engine='numba', ")],
        env=env, capture_output=True, text=True, cwd=ROOT)
    assert forced.returncode == 1
    assert "RuntimeError: engine='numba' needs numba installed" in forced.stderr
