"""The pole equation of the cosine model and its solvers (docs/models.md §3).

The stress pole lies at the polar angle Θ_a from the acetabular axis that solves
``tan(Θ_a − ϑ_Ra) = sin²Θ_a / (π − Θ_a + sin Θ_a cos Θ_a)``. It is solved here,
vectorised, by safeguarded Newton steps started from cubic Hermite tables of the root:
for Θ_a itself away from the rim, and for its complement u = π − Θ_a near the rim
(ε = π/2 − ϑ_Ra < ``_EPS_SWITCH``), where the Θ_a form cancels. The tables and the plain
arithmetic helpers are shared with the scalar and compiled paths
(:mod:`hipmodel._scalar`, :mod:`hipmodel._kernel`, :mod:`hipmodel._jit`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["pole_angle"]

FloatArray = NDArray[np.float64]
_sin, _cos = np.sin, np.cos


def _g(theta, theta_r):
    """Pole equation of §3.1 multiplied out (no tangent, smooth on the bracket)."""
    d = np.pi - theta + np.sin(theta) * np.cos(theta)
    return np.sin(theta - theta_r) * d - np.sin(theta) ** 2 * np.cos(theta - theta_r)


def _dg(theta, theta_r):
    s, c = np.sin(theta), np.cos(theta)
    d = np.pi - theta + s * c
    return np.cos(theta - theta_r) * (d - 2 * s * c) - s * s * np.sin(theta - theta_r)


def _bisect(theta_r, iterations=60):
    lo = np.array(theta_r, dtype=float)
    hi = lo + np.pi / 2
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        neg = _g(mid, theta_r) < 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return 0.5 * (lo + hi)


def _slope(theta, theta_r):
    """dΘ_a/dϑ_Ra along the root, by implicit differentiation of g(Θ_a, ϑ_Ra) = 0."""
    s = np.sin(theta)
    d = np.pi - theta + s * np.cos(theta)
    g_t = -np.cos(theta - theta_r) * d - s * s * np.sin(theta - theta_r)
    return -g_t / _dg(theta, theta_r)


# Cubic Hermite table of the root over ϑ_Ra ∈ [0, π/2]: a start within ~1e-13 rad, so a
# single safeguarded Newton step confirms it.
_TABLE_N = 4096
_TABLE_H = (np.pi / 2) / _TABLE_N
_TABLE_X = np.arange(_TABLE_N + 1) * _TABLE_H
_TABLE_Y = _bisect(_TABLE_X)
_TABLE_D = np.where(_TABLE_X > 0, _slope(_TABLE_Y, _TABLE_X), 0.0) * _TABLE_H
_TABLE_D[0] = 2 * (_TABLE_Y[1] - _TABLE_Y[0]) - _TABLE_D[1]  # one-sided at ϑ_Ra = 0


def _table(t):
    k = np.minimum((t * (1.0 / _TABLE_H)).astype(np.intp), _TABLE_N - 1)
    u = t * (1.0 / _TABLE_H) - k
    return _hermite(u, _TABLE_Y[k], _TABLE_Y[k + 1], _TABLE_D[k], _TABLE_D[k + 1])


def _hermite(u, y0, y1, d0, d1):
    """Cubic Hermite interpolation at u ∈ [0, 1] (plain arithmetic: floats or arrays)."""
    u2 = u * u
    return y0 + u * d0 + u2 * (3 * (y1 - y0) - 2 * d0 - d1) + u2 * u * (2 * (y0 - y1) + d0 + d1)


def _g_dg(x, s, c, st, ct):
    """g of :func:`_g` and its derivative at x, from s, c = sin x, cos x and st, ct =
    sin ϑ_Ra, cos ϑ_Ra (plain arithmetic: floats or arrays)."""
    s_d = s * ct - c * st  # sin(Θ − ϑ_Ra)
    c_d = c * ct + s * st  # cos(Θ − ϑ_Ra)
    d = np.pi - x + s * c
    return s_d * d - s * s * c_d, c_d * (d - 2 * s * c) - s * s * s_d


def _newton(x, t, st, ct, lo, hi):
    """One safeguarded Newton step of g on the bracket (lo, hi); sin/cos of ϑ_Ra given."""
    g, dg = _g_dg(x, np.sin(x), np.cos(x), st, ct)
    neg = g < 0
    lo = np.where(neg, x, lo)
    hi = np.where(neg, hi, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = x - g / dg
    # Bisect only when Newton leaves the bracket by more than round-off: at the root the
    # sign of g is noise and x itself is a bracket end.
    slack = 1e-12
    xn = np.where((xn >= lo - slack) & (xn <= hi + slack), xn, 0.5 * (lo + hi))
    return xn, lo, hi


#: Below this complement ε = π/2 − ϑ_Ra [rad] the pole equation is solved for the
#: complement u = π − Θ_a of the pole instead of Θ_a: there d = π − Θ_a + sin Θ_a cos Θ_a
#: and cos(Θ_a − π/2) cancel (the error of the Θ_a form grows like 1e-17/ε³ and is
#: round-off only above ε ≈ 0.3 rad); at and above it the Θ_a form is kept unchanged.
_EPS_SWITCH = 0.4
#: Below this u [rad] d(u) = u − sin u cos u is summed as a series (no cancellation).
_U_SERIES = 1.0
# d(u) = (x − sin x)/2 with x = 2u, = 4u³ Σ_k (−1)^k (4u²)^k / (2k+3)!; twelve terms
# leave < 2e-18 relative for u < 1.
_D_COEF = tuple((-1.0) ** k / float(np.prod(np.arange(1, 2 * k + 4, dtype=float)))
                for k in range(12))


def _series(u):
    y = 4.0 * u * u
    acc = _D_COEF[-1]
    for coef in _D_COEF[-2::-1]:
        acc = acc * y + coef
    return acc


def _d_of_u(u, s, c):
    """d = π − Θ_a + sin Θ_a cos Θ_a = u − sin u cos u at u = π − Θ_a, from s, c = sin u,
    cos u; by its series below ``_U_SERIES`` (plain arithmetic: floats or arrays)."""
    if isinstance(u, float):
        return (4.0 * u * u * u) * _series(u) if u < _U_SERIES else u - s * c
    return np.where(u < _U_SERIES, (4.0 * u * u * u) * _series(u), u - s * c)


def _dn_of_u(u, s, c):
    """d(u)/u³ (→ 2/3 as u → 0), which neither cancels nor underflows."""
    if isinstance(u, float):
        return 4.0 * _series(u) if u < _U_SERIES else (u - s * c) / (u * u * u)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        direct = (u - s * c) / (u * u * u)  # used only for u ≥ 1
    return np.where(u < _U_SERIES, 4.0 * _series(u), direct)


def _ratios(x, e):
    """sin u / u, sin(u − ε) / u, cos u, cos(u − ε) and d(u)/u³ at u = x: the pole
    equation near the rim in quantities of order one, so that nothing under- or
    overflows even for ε ~ 1e-300 (ufuncs and plain arithmetic: floats or arrays)."""
    s, c = _sin(x), _cos(x)
    sa, ca = _sin(x - e), _cos(x - e)
    if isinstance(x, float):
        s, c, sa, ca = float(s), float(c), float(sa), float(ca)
    return s / x, sa / x, c, ca, _dn_of_u(x, s, c)


def _G_dG(sigma, alpha, c, ca, dn, x):
    """Pole equation in u = π − Θ_a, ε = π/2 − ϑ_Ra, divided through by powers of u:
    ``G(u) = g(π − u) = cos(u − ε) d(u) − sin²u sin(u − ε)``, returned as G/u³ and
    G'(u)/u² (from :func:`_ratios` at x = u). G decreases through its root on
    (ε, ε + π/2); the Newton step is ``u (G/u³) / (G'/u²)`` (plain arithmetic)."""
    s2 = sigma * sigma
    return ca * dn - s2 * alpha, s2 * ca - alpha * (dn * x * x + 2.0 * sigma * c)


def _bisect_u(eps, iterations=100):
    lo = np.array(eps, dtype=float)
    hi = lo + np.pi / 2
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        G, _ = _G_dG(*_ratios(mid, eps), mid)
        pos = G > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    return 0.5 * (lo + hi)


# Cubic Hermite table of u(ε) over ε ∈ [0, _EPS_SWITCH], slopes du/dε = −G_ε/G_u; at
# ε = 0, u = 0 with slope 3 (u = 3ε − 4ε³/5 + …). Relative error of the start → 0 with ε.
_UTABLE_N = 1024
_UTABLE_H = _EPS_SWITCH / _UTABLE_N
_UTABLE_X = np.arange(_UTABLE_N + 1) * _UTABLE_H
_UTABLE_Y = _bisect_u(_UTABLE_X)


def _u_slope(u, eps):
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma, alpha, c, ca, dn = _ratios(u, eps)
        _, G_u = _G_dG(sigma, alpha, c, ca, dn, u)
        return -(alpha * dn * u * u + sigma * sigma * ca) / G_u


_UTABLE_D = np.where(_UTABLE_X > 0, _u_slope(_UTABLE_Y, _UTABLE_X), 3.0) * _UTABLE_H
_UTABLE_Y[0] = 0.0


def _utable(e):
    k = np.minimum((e * (1.0 / _UTABLE_H)).astype(np.intp), _UTABLE_N - 1)
    w = e * (1.0 / _UTABLE_H) - k
    return _hermite(w, _UTABLE_Y[k], _UTABLE_Y[k + 1], _UTABLE_D[k], _UTABLE_D[k + 1])


def _newton_u(x, e, lo, hi):
    """One safeguarded Newton step of G (u form) on (lo, hi)."""
    G, dG = _G_dG(*_ratios(x, e), x)
    pos = G > 0
    lo = np.where(pos, x, lo)
    hi = np.where(pos, hi, x)
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = x - x * (G / dG)
    # The slack is relative: u itself may be 1e-11 rad.
    slack = 1e-12 * x
    xn = np.where((xn >= lo - slack) & (xn <= hi + slack), xn, 0.5 * (lo + hi))
    return xn, lo, hi


def _iterate(step, x0, args, lo, hi, tol, max_iter, scale):
    """First Newton step for every hip, then more, on their own, for the hips whose step
    was not negligible (|step| < tol · scale(x)), so that a hip's result does not depend
    on its batch."""
    x, lo, hi = step(x0, *args, lo, hi)
    todo = np.flatnonzero(np.abs(x - x0) >= tol * scale(x0))
    for _ in range(max_iter):
        if todo.size == 0:
            break
        xi, lo_i, hi_i = step(x[todo], *(a[todo] for a in args), lo[todo], hi[todo])
        more = np.abs(xi - x[todo]) >= tol * scale(x[todo])
        x[todo], lo[todo], hi[todo] = xi, lo_i, hi_i
        todo = todo[more]
    return x


def _solve(tr, eps, tol, max_iter):
    """Θ_a and u = π − Θ_a of flat arrays of hips with 0 ≤ ϑ_Ra < π/2, ε = π/2 − ϑ_Ra > 0,
    each computed where it is accurate: Θ_a directly for ε ≥ _EPS_SWITCH, u (and
    Θ_a = π − u) below."""
    ta = np.empty_like(tr)
    u = np.empty_like(tr)
    near = eps < _EPS_SWITCH
    far = np.flatnonzero(~near)
    if far.size:
        t = tr[far]
        st, ct = np.sin(t), np.cos(t)
        x = _iterate(_newton, _table(t), (t, st, ct), t, t + np.pi / 2, tol, max_iter,
                     lambda v: 1.0)
        # ϑ_Ra = 0 is the symmetric case: the pole is on the axis; elsewhere keep the
        # round-off slack of the last step inside the bracket.
        x = np.where(t == 0.0, 0.0, np.clip(x, t, t + np.pi / 2))
        ta[far] = x
        u[far] = np.pi - x
    close = np.flatnonzero(near)
    if close.size:
        e = eps[close]
        x = _iterate(_newton_u, _utable(e), (e,), e, e + np.pi / 2, tol, max_iter,
                     lambda v: v)
        x = np.clip(x, e, e + np.pi / 2)
        u[close] = x
        ta[close] = np.pi - x
    return ta, u


_PI_LO = 1.2246467991473532e-16  # π − float(π)


def _frontal_complement(theta_ce, theta_r, signed):
    """ε = 90° − |ϑ_Ra| in the frontal plane from its parts: ``ϑCE + ϑR`` on the lateral
    side (exact as it tends to 0), ``π − ϑCE − ϑR`` on the medial side, with π in two
    parts and the rounding of π − ϑCE carried (TwoSum), so that it too keeps its
    relative accuracy as ϑCE + ϑR → π (plain arithmetic: floats or arrays)."""
    lateral = theta_ce + theta_r
    a = np.pi - theta_ce
    b = a - np.pi
    err = (np.pi - (a - b)) + (-theta_ce - b)
    medial = ((a - theta_r) + err) + _PI_LO
    if isinstance(signed, float):
        return lateral if signed >= 0 else medial
    return np.where(signed >= 0, lateral, medial)


def _complement(tr, complement):
    """ε = π/2 − ϑ_Ra: the one given (computed by the caller from its parts, without
    cancellation) or, failing that, from ϑ_Ra itself."""
    if complement is None:
        return np.pi / 2 - tr
    return np.broadcast_to(np.asarray(complement, dtype=float), tr.shape)


def pole_angle(
    theta_ra: ArrayLike,
    *,
    tol: float = 1e-10,
    max_iter: int = 60,
    complement: ArrayLike | None = None,
) -> FloatArray:
    """Polar angle Θ_a of the stress pole from the acetabular axis (§3.1).

    Solves ``tan(Θ_a − ϑ_Ra) = sin²Θ_a / (π − Θ_a + sin Θ_a cos Θ_a)`` on
    ``(ϑ_Ra, ϑ_Ra + π/2)`` by a safeguarded Newton iteration, vectorised: the start
    comes from a cubic Hermite table of the root, a step that leaves the bracket is
    replaced by bisection, the bracket shrinks with the sign of the residual, and only
    the hips not yet converged are iterated again. Near the rim (ε = π/2 − ϑ_Ra < 0.4 rad)
    the same equation is solved for u = π − Θ_a,
    ``tan(u − ε) = (u − sin u cos u) / sin²u``, which does not cancel.

    Parameters
    ----------
    theta_ra : array_like
        Angle between the load carried by the acetabulum and its axis of symmetry,
        ``0 ≤ ϑ_Ra < π/2`` [rad].
    tol : float, optional
        Convergence threshold on the Newton step [rad]; near the rim relative to u.
    max_iter : int, optional
        Iteration limit; the bisection fallback halves the bracket each time.
    complement : array_like, optional
        ε = π/2 − ϑ_Ra [rad] computed by the caller without cancellation (e.g.
        ϑCE + ϑR); near the rim the result depends on ε alone, and ``π/2 − theta_ra``
        would lose its relative accuracy.

    Returns
    -------
    ndarray
        Θ_a [rad]; NaN where ``ϑ_Ra`` is outside ``[0, π/2)``.

    Examples
    --------
    >>> round(float(np.degrees(pole_angle(np.radians(50.71)))), 2)
    74.66
    """
    ta, _ = _pole(theta_ra, complement, tol, max_iter)
    return ta


def _pole(theta_ra, complement, tol=1e-10, max_iter=60):
    """Θ_a and u = π − Θ_a (both NaN outside the domain), shaped like ``theta_ra``."""
    tr = np.asarray(theta_ra, dtype=float)
    shape = tr.shape
    eps = _complement(tr, complement).ravel()
    tr = tr.ravel()
    ok = (tr >= 0.0) & (eps > 0.0)
    ta, u = _solve(np.where(ok, tr, 0.25), np.where(ok, eps, np.pi / 2 - 0.25), tol,
                   max_iter)
    return (np.where(ok, ta, np.nan).reshape(shape), np.where(ok, u, np.nan).reshape(shape))

