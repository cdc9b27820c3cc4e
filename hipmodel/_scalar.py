"""One-hip fast paths of the reduction model and the frontal-plane contact stress.

numpy spends about a microsecond per operation on arrays of one element, so a single
hip through the vectorised code costs ~300 µs. These functions repeat the *same*
floating-point operations in the same order on Python floats. Transcendental functions
go through the same numpy ufuncs as the vectorised code (numpy may use SIMD kernels
that differ from libm in the last bit), square roots through ``math.sqrt`` (correctly
rounded, like ``np.sqrt``). A hip therefore gets bit-identical results alone or in a
batch; ``tests/hipmodel/test_scalar_path.py`` checks this.

Both functions return None when the case is outside the model, so that the caller
runs the vectorised code, which raises the explanatory error.
"""

from __future__ import annotations

import math

import numpy as np

from hipmodel.force import (
    _GROUP_INDEX,
    _GROUP_OF,
    _NINE,
    _TROCHANTERIC,
    LEG_WEIGHT_FRACTION,
    ForceResult,
    _cofactors,
)
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M
from hipmodel.stress import (
    _EPS_SWITCH,
    _TABLE_D,
    _TABLE_H,
    _TABLE_N,
    _TABLE_Y,
    _UTABLE_D,
    _UTABLE_H,
    _UTABLE_N,
    _UTABLE_Y,
    MIN_FUNCTIONAL_ANGLE,
    StressResult,
    _frontal_complement,
    _G_dG,
    _g_dg,
    _hermite,
    _ratios,
)

_sin, _cos, _arctan2 = np.sin, np.cos, np.arctan2
_sqrt = math.sqrt
_PI = float(np.pi)
_HALF_PI = _PI / 2

_REF_X, _REF_Z = REFERENCE_PELVIS_M["x"], REFERENCE_PELVIS_M["z"]
_REF_H, _REF_C = REFERENCE_PELVIS_M["H"], REFERENCE_PELVIS_M["C"]
_P = [tuple(float(v) for v in row) for row in _NINE.pelvic]
_F = [tuple(float(v) for v in row) for row in _NINE.femoral]
_TROCH = [bool(t) for t in _TROCHANTERIC]
_PCSA = [float(a) for a in _NINE.pcsa]
_GROUP = [int(g) for g in _GROUP_OF]
_IDX = [list(idx) for idx in _GROUP_INDEX]
_TY = _TABLE_Y.tolist()
_TD = _TABLE_D.tolist()
_INV_H = 1.0 / _TABLE_H
_UY = _UTABLE_Y.tolist()
_UD = _UTABLE_D.tolist()
_INV_UH = 1.0 / _UTABLE_H


def resultant_force_scalar(l: float, C: float, H: float, z: float, x: float
                           ) -> ForceResult | None:
    """:func:`hipmodel.force.resultant_force` for one hip already range-checked [m].

    Returns None outside the model (negative group tension, singular system).
    """
    s = 0.24 * l / FEMUR_LENGTH_M
    c = _sqrt(1.0 - s * s)
    hx, sz = x / _REF_X, z / _REF_Z
    hh, cc = H / _REF_H, C / _REF_C
    parts = []
    for i in range(9):
        P, F = _P[i], _F[i]
        if _TROCH[i]:
            fx0, fz0 = F[0] * hx, F[2] * sz
        else:
            fx0, fz0 = F[0], F[2]
        px, py, pz = P[0] * hh, P[1], P[2] * cc
        dx = (fx0 * c - fz0 * s) - px
        dy = F[1] - py
        dz = (fx0 * s + fz0 * c) - pz
        k = _PCSA[i] / _sqrt(dx * dx + dy * dy + dz * dz)
        ax, ay, az = dx * k, dy * k, dz * k
        parts.append((ax, ay, az, py * az - pz * ay, pz * ax - px * az, px * ay - py * ax))
    # g[component][group], summed in the order of the vectorised code.
    g = [[0.0, 0.0, 0.0] for _ in range(6)]
    for grp, idx in enumerate(_IDX):
        for comp in range(6):
            acc = 0.0
            for i in idx[1:]:
                acc = acc + parts[i][comp]
            g[comp][grp] = acc + parts[idx[0]][comp]
    w = 1.0 - LEG_WEIGHT_FRACTION
    rhs_y = -(0.5 * l - LEG_WEIGHT_FRACTION * 0.24 * l)
    c10, c11, c12, det = _cofactors(g[3], g[4], g[5])
    if not abs(det) > 1e-18:
        return None
    inv = rhs_y / det
    sigma = (c10 * inv, c11 * inv, c12 * inv)
    if not (sigma[0] >= 0.0 and sigma[1] >= 0.0 and sigma[2] >= 0.0):
        return None
    R = [g[j][0] * sigma[0] + g[j][1] * sigma[1] + g[j][2] * sigma[2] for j in range(3)]
    R[0] += w
    mag = _sqrt(R[0] * R[0] + R[1] * R[1] + R[2] * R[2])
    theta = _arctan2(-R[2], R[0])
    return ForceResult(
        R=np.array(R),
        magnitude=np.asarray(mag),
        theta_R=np.asarray(theta),
        tensions=np.array(sigma),
        muscle_forces=np.array([sigma[_GROUP[i]] * _PCSA[i] for i in range(9)]),
        valid=np.asarray(True),
    )


def _pole_angle(t: float, tol: float = 1e-10, max_iter: int = 60) -> float:
    """:func:`hipmodel.stress.pole_angle` for one ``0 ≤ ϑ_Ra < π/2``, ε ≥ 0.4 rad [rad]."""
    st, ct = float(_sin(t)), float(_cos(t))
    k = min(int(t * _INV_H), _TABLE_N - 1)
    u = t * _INV_H - k
    x0 = _hermite(u, _TY[k], _TY[k + 1], _TD[k], _TD[k + 1])
    lo, hi = t, t + _HALF_PI
    x = x0
    step = math.inf
    it = -1  # the first step is not counted against max_iter, as in pole_angle
    while it < max_iter and step >= tol:
        gv, dg = _g_dg(x, float(_sin(x)), float(_cos(x)), st, ct)
        if gv < 0:
            lo = x
        else:
            hi = x
        xn = x - gv / dg if dg != 0.0 else math.nan
        if not (lo - 1e-12 <= xn <= hi + 1e-12):
            xn = 0.5 * (lo + hi)
        step = abs(xn - x)
        x = xn
        it += 1
    if t == 0.0:
        return 0.0
    return min(max(x, t), t + _HALF_PI)


def _pole_complement(e: float, tol: float = 1e-10, max_iter: int = 60) -> float:
    """u = π − Θ_a of :func:`hipmodel.stress.pole_angle` for one ε = π/2 − ϑ_Ra in
    (0, 0.4) rad, the same steps as its vectorised u form [rad]."""
    k = min(int(e * _INV_UH), _UTABLE_N - 1)
    w = e * _INV_UH - k
    x = _hermite(w, _UY[k], _UY[k + 1], _UD[k], _UD[k + 1])
    lo, hi = e, e + _HALF_PI
    scale = x
    step = math.inf
    it = -1
    while it < max_iter and step >= tol * scale:
        sigma, alpha, c, ca, dn = _ratios(x, e)
        gv, dg = _G_dG(sigma, alpha, c, ca, dn, x)
        if gv > 0:
            lo = x
        else:
            hi = x
        xn = x - x * (gv / dg) if dg != 0.0 else math.nan
        slack = 1e-12 * x
        if not (lo - slack <= xn <= hi + slack):
            xn = 0.5 * (lo + hi)
        step = abs(xn - x)
        scale = x
        x = xn
        it += 1
    return min(max(x, e), e + _HALF_PI)


def contact_stress_frontal_scalar(R: float, theta_r: float, theta_ce: float, r: float,
                                  min_functional_angle: float = MIN_FUNCTIONAL_ANGLE
                                  ) -> StressResult | None:
    """:func:`hipmodel.stress.contact_stress_frontal` for one hip already range-checked.

    Returns None outside the model (force at or beyond the acetabular rim, or a
    weight-bearing area below ``min_functional_angle`` [rad], by default
    :data:`hipmodel.stress.MIN_FUNCTIONAL_ANGLE`).
    """
    signed = _HALF_PI - theta_ce - theta_r
    theta_ra = abs(signed)
    eps = _frontal_complement(theta_ce, theta_r, signed)  # from its parts, no cancelling
    if not (R > 0 and eps > 0):
        return None
    far = eps >= _EPS_SWITCH
    if far:
        ta = _pole_angle(theta_ra)
        tf = _PI - ta
    else:  # near the rim: u = π − Θ_a from ε, nothing cancels
        tf = _pole_complement(eps)
        ta = _PI - tf
    if not tf >= min_functional_angle:
        return None
    if far:
        d = _PI - ta + float(_sin(ta)) * float(_cos(ta))
        p0 = 3.0 * R * float(_cos(ta - theta_ra)) / (2.0 * (r * r) * d)
        pmax = p0 if ta <= _HALF_PI else p0 * float(_cos(ta - _HALF_PI))
        gp = -(p0 / r) * float(_cos(ta))
    else:
        sigma, alpha, cu, _, dn = _ratios(tf, eps)
        p0 = 3.0 * R * alpha / (2.0 * (r * r) * (tf * tf) * dn)
        pmax = p0 if ta <= _HALF_PI else 3.0 * R * alpha * sigma / (2.0 * (r * r) * tf * dn)
        gp = (p0 / r) * cu
    inside = ta <= _HALF_PI
    side = 1.0 if signed >= 0 else -1.0
    theta = side * ta - _HALF_PI + theta_ce
    return StressResult(
        pole=np.array([-float(_cos(theta)), 0.0, -float(_sin(theta))]),
        pole_theta=np.asarray(theta),
        pole_phi=np.asarray(_PI if theta > 0 else 0.0),
        theta_a=np.asarray(ta),
        p0=np.asarray(p0),
        p_max=np.asarray(pmax),
        gradient_index=np.asarray(gp),
        functional_angle=np.asarray(tf),
        pole_in_weight_bearing_area=np.asarray(inside),
        valid=np.asarray(True),
        reason=np.asarray(""),
    )
