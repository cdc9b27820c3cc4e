"""Compiled kernel of :func:`hipmodel.analysis.analyse_batch` (numba): the reduction
model (docs/models.md §2) and the frontal-plane contact stress (§3.1-3.2) hip by hip,
written straight into preallocated outputs, without the GIL.

It repeats the floating-point operations of :mod:`hipmodel._scalar` (which are those
of the vectorised code, in the same order): the muscle sums of the force over blocks
of 256 hips in straight loops (SIMD; sqrt and division are exact IEEE operations, so
the bits do not change), the rest hip by hip;
only sin, cos and atan2 come from the C library instead of numpy's loops, which may
differ in the last bit, so float64 results equal those of the numpy kernel
(:mod:`hipmodel._kernel`, kept as the fallback and the reference of the tests) within
1e-12 (``tests/hipmodel/test_jit.py``). ``fastmath`` is off: no reassociation.

float32 outputs are the float64 results rounded once (relative error ≤ 2⁻²⁴ ≈ 6e-8 per
value, validity decided in float64).

numba is imported only when the first batch needs it (it takes ~0.6 s), and compiled
functions are cached on disk (``cache=True``: next to this file, or under
``NUMBA_CACHE_DIR`` / the user's cache directory when the install is read-only; without
any writable place the functions are compiled in memory at every start). If numba is
missing or fails, :func:`kernel` returns None and the numpy kernel runs.
"""

from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

import hipmodel.stress as _st
from hipmodel.force import _GROUP_INDEX, _GROUP_OF, _NINE, _TROCHANTERIC, LEG_WEIGHT_FRACTION
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M
from hipmodel.validation import PARAMETERS

__all__ = ["kernel", "BOUNDS", "INPUT_NAMES"]

INPUT_NAMES = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm", "r_mm", "ce_deg")


def _bounds() -> np.ndarray:
    """(7, 5): SI factor f, lower and upper bound in the parameter's unit with the
    tolerance of :func:`hipmodel.validation.check_range` (as analysis._within), and the
    same two bounds in SI shrunk by 1e-12 relative: a value strictly between those is
    within range without the division v/f (the exact test decides the others)."""
    rows = []
    for name in INPUT_NAMES:
        p = PARAMETERS[name]
        tol = 1e-9 * max(abs(p.minimum), abs(p.maximum), 1.0)
        lo, hi = p.minimum - tol, p.maximum + tol
        f = p.si_factor
        inner = (lo * f + 1e-12 * abs(lo * f), hi * f - 1e-12 * abs(hi * f))
        rows.append((f, lo, hi, *inner))
    return np.array(rows, dtype=np.float64)


BOUNDS = _bounds()

# Muscles in the order of the sums of force._solve_flat: per group idx[1:], then idx[0];
# FIRST marks the first term of a group's sum.
_ORDER_L = [i for idx in _GROUP_INDEX for i in idx[1:] + idx[:1]]
_FIRST_L = [idx[1] if len(idx) > 1 else idx[0] for idx in _GROUP_INDEX]
_ORDER = np.array(_ORDER_L, dtype=np.int64)
_FIRST = np.array([i in _FIRST_L for i in range(9)], dtype=np.bool_)
_P = np.ascontiguousarray(_NINE.pelvic, dtype=np.float64)
_F = np.ascontiguousarray(_NINE.femoral, dtype=np.float64)
_TROCH = np.array([bool(t) for t in _TROCHANTERIC], dtype=np.bool_)
_PCSA = np.ascontiguousarray(_NINE.pcsa, dtype=np.float64)
_GROUP = np.array([int(g) for g in _GROUP_OF], dtype=np.int64)
_TY, _TD = np.ascontiguousarray(_st._TABLE_Y), np.ascontiguousarray(_st._TABLE_D)
_UY, _UD = np.ascontiguousarray(_st._UTABLE_Y), np.ascontiguousarray(_st._UTABLE_D)
_D_COEF = np.array(_st._D_COEF, dtype=np.float64)
_CONST = np.array([
    float(FEMUR_LENGTH_M), REFERENCE_PELVIS_M["x"], REFERENCE_PELVIS_M["z"],
    REFERENCE_PELVIS_M["H"], REFERENCE_PELVIS_M["C"], LEG_WEIGHT_FRACTION,
    1.0 / _st._TABLE_H, float(_st._TABLE_N), 1.0 / _st._UTABLE_H, float(_st._UTABLE_N),
    _st._EPS_SWITCH, _st.MIN_FUNCTIONAL_ANGLE, _st._U_SERIES, _st._PI_LO,
], dtype=np.float64)

_lock = threading.Lock()
_compiled: dict[str, Any] = {}


def kernel() -> Any:
    """The compiled per-block function, or None without numba (or with
    ``HIPSTRESS_NUMBA=0`` in the environment)."""
    if "hips" in _compiled:
        return _compiled["hips"]
    with _lock:
        if "hips" not in _compiled:
            fn = None
            if os.environ.get("HIPSTRESS_NUMBA", "1") != "0":
                try:
                    from hipmodel._jit_numba import hips
                    fn = hips
                except Exception:  # noqa: BLE001 - any failure: the numpy kernel runs
                    fn = None
            _compiled["hips"] = fn
    return _compiled["hips"]
