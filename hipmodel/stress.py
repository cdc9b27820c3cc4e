"""Contact stress on the articular sphere: the cosine model.

The femoral head and the acetabulum are congruent spheres of radius r, the acetabulum a
hemisphere, the cartilage linear-elastic, so that ``p = p0 cos ν`` (ν the angle from
the stress pole P) wherever ``cos ν > 0`` on the acetabular hemisphere, and the stress
transmits the resultant force R (hip-models.md §3).

All functions take scalars or arrays. R may be given normalised to body weight, in
which case stresses come out as p/W_B [m⁻²]; in newtons it gives pascals.

References
----------
.. [1] Ipavec M, Brand RA, Pedersen DR, Mavčič B, Kralj-Iglič V, Iglič A (1999).
   Mathematical modelling of stress in the hip during gait. J Biomech 32:1229-1235.
   doi:10.1016/S0021-9290(99)00119-4
.. [2] Iglič A, Kralj-Iglič V (1999). Computer system for determination of hip joint
   contact stress distribution from standard AP pelvic radiograph. Radiol Oncol 33:263.
.. [3] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, Eqs. 4.40-4.50 (acetabular frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.geometry import acetabular_frame, model_to_anatomical
from hipmodel.validation import ModelDomainError, check_range

__all__ = [
    "AcetabularStress",
    "StressResult",
    "pole_angle",
    "acetabular_stress",
    "contact_stress",
    "contact_stress_frontal",
    "frontal_force",
    "pelvic_to_acetabular",
    "measured_force_stress",
    "stress_field",
    "hemisphere_load",
    "pole_angles",
    "MIN_FUNCTIONAL_ANGLE",
    "MIN_FUNCTIONAL_ANGLE_DEG",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
_sin, _cos = np.sin, np.cos

#: Smallest functional angle ϑ_F of the weight-bearing area (area / 2r²) for which the
#: cosine model gives a result [deg]. Below it the loaded band, r ϑ_F wide (4.4 mm at
#: r = 25 mm), is no wider than the cartilage layers are thick, which the model treats as
#: thin; the predicted peak there exceeds 20 MPa at 70 kg, ten times the damage threshold.
#: Dysplastic hips average ϑ_F = 66.8°, normal ones 117.0° (Mavčič et al. 2002, spec §5).
#: Reached at ϑCE + ϑR ≈ 3.34° in the frontal plane.
MIN_FUNCTIONAL_ANGLE_DEG = 10.0
#: :data:`MIN_FUNCTIONAL_ANGLE_DEG` in radians.
MIN_FUNCTIONAL_ANGLE = float(np.radians(MIN_FUNCTIONAL_ANGLE_DEG))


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


@dataclass(frozen=True)
class AcetabularStress:
    """Stress pole and peak in the acetabular frame (§3.1, §3.3).

    Attributes
    ----------
    theta_a : ndarray
        Polar angle of the pole from the acetabular axis Θ_a [rad].
    phi_a : ndarray
        Azimuth of the pole about the axis Φ_a (= azimuth of the load) [rad].
    p0 : ndarray
        Stress at the pole [Pa, or m⁻² for R/W_B].
    p_max : ndarray
        Peak stress on the weight-bearing area [same unit as p0].
    functional_angle : ndarray
        ϑ_F = π − Θ_a = area of the weight-bearing area / 2r² [rad], to full relative
        accuracy also when it is small.
    gradient_index : ndarray
        ``G_p = −(p0/r) cos Θ_a = (p0/r) cos ϑ_F``, the stress gradient at the rim in
        the azimuth of the pole [Pa/m, or m⁻³ for R/W_B].
    """

    theta_a: FloatArray
    phi_a: FloatArray
    p0: FloatArray
    p_max: FloatArray
    functional_angle: FloatArray
    gradient_index: FloatArray


def acetabular_stress(
    R: ArrayLike,
    theta_ra: ArrayLike,
    phi_ra: ArrayLike,
    r: ArrayLike,
    *,
    complement: ArrayLike | None = None,
) -> AcetabularStress:
    """Cosine contact stress for a load of arbitrary direction, acetabular frame (§3.1).

    Parameters
    ----------
    R : array_like
        Magnitude of the resultant force [N or W_B].
    theta_ra : array_like
        Angle between the load and the acetabular axis, ``0 ≤ ϑ_Ra < π/2`` [rad].
    phi_ra : array_like
        Azimuth of the load about the axis [rad].
    r : array_like
        Radius of the articular sphere [m].
    complement : array_like, optional
        ε = π/2 − ϑ_Ra [rad], the angle between the load and the plane of the rim,
        computed by the caller without cancellation (see :func:`pole_angle`); by
        default ``π/2 − theta_ra``.

    Returns
    -------
    AcetabularStress
        NaN outside ``0 ≤ ϑ_Ra < π/2``. No limit on the size of the weight-bearing area
        is applied here (see :data:`MIN_FUNCTIONAL_ANGLE`).

    Notes
    -----
    ``p0 = 3 R cos(Θ_a − ϑ_Ra) / (2 r² (π − Θ_a + sin Θ_a cos Θ_a))`` (Daniel 2004,
    Eq. 4.46); the peak is ``p0`` if ``Θ_a ≤ π/2`` else ``p0 cos(Θ_a − π/2)``, at the
    rim. Near the rim (ε < 0.4 rad) the same quantities are formed from u = π − Θ_a
    and ε, where nothing cancels: ``p0 = 3 R sin(u − ε) / (2 r² d(u))``,
    ``d(u) = u − sin u cos u`` (a series for u < 1), ``p_max = p0 sin u``,
    ``ϑ_F = u``, ``G_p = (p0/r) cos u``. As ε → 0, u ≈ 3ε, p0 ≈ R/(6 r² ε²) and
    p_max ≈ R/(2 r² ε).
    """
    R, tr, phi, r = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (R, theta_ra, phi_ra, r)))
    eps = _complement(tr, complement)
    shape = tr.shape
    R, tr, r, eps = (np.ravel(v) for v in (R, tr, r, eps))
    ta, u = (np.ravel(v) for v in _pole(tr, eps))
    p0, pmax, tf, gp = (np.full(ta.shape, np.nan) for _ in range(4))
    near = eps < _EPS_SWITCH
    i = np.flatnonzero(~near)  # Θ_a form, as published
    if i.size:
        t = ta[i]
        d = np.pi - t + np.sin(t) * np.cos(t)
        p0[i] = 3.0 * R[i] * np.cos(t - tr[i]) / (2.0 * r[i] ** 2 * d)
        pmax[i] = np.where(t <= np.pi / 2, p0[i], p0[i] * np.cos(t - np.pi / 2))
        tf[i] = np.pi - t
        gp[i] = -(p0[i] / r[i]) * np.cos(t)
    i = np.flatnonzero(near)  # u form near the rim
    if i.size:
        x = u[i]
        sigma, alpha, cx, _, dn = _ratios(x, eps[i])
        # p0 ~ 1/ε² overflows below ε ≈ 1e-153 (then u² underflows): inf, as it should.
        with np.errstate(over="ignore", divide="ignore"):
            p0[i] = 3.0 * R[i] * alpha / (2.0 * r[i] ** 2 * (x * x) * dn)
            # p0 sin u, with the u of sin u cancelled against one of p0's.
            rim = 3.0 * R[i] * alpha * sigma / (2.0 * r[i] ** 2 * x * dn)
            pmax[i] = np.where(ta[i] <= np.pi / 2, p0[i], rim)
            gp[i] = (p0[i] / r[i]) * cx
        tf[i] = x
    return AcetabularStress(
        ta.reshape(shape), phi + 0.0 * ta.reshape(shape), p0.reshape(shape),
        pmax.reshape(shape), tf.reshape(shape), gp.reshape(shape),
    )


@dataclass(frozen=True)
class StressResult:
    """Contact stress on the articular sphere.

    Attributes
    ----------
    pole : ndarray, shape (..., 3)
        Unit vector from the head centre to the stress pole, model frame.
    pole_theta : ndarray
        Angle of the pole from the vertical Θ [rad], signed: positive when the pole
        lies on the lateral side (the convention of the literature in the frontal
        plane).
    pole_phi : ndarray
        Azimuth of the pole in the anatomical frame, 0 medial, π/2 anterior, π
        lateral [rad].
    theta_a : ndarray
        Angle of the pole from the acetabular axis Θ_a [rad].
    p0 : ndarray
        Stress at the pole [Pa, or m⁻² for R/W_B].
    p_max : ndarray
        Peak contact stress [same unit].
    gradient_index : ndarray
        Stress gradient index at the lateral rim G_p [Pa/m, or m⁻³ for R/W_B];
        positive when the pole lies outside the weight-bearing area.
    functional_angle : ndarray
        Functional angle of the weight-bearing area ϑ_F = area / 2r² [rad].
    pole_in_weight_bearing_area : ndarray of bool
        Whether the pole lies on the acetabular hemisphere.
    valid : ndarray of bool
        False where the case is outside the model (NaN there).
    reason : ndarray of str
        Why a case is not valid, ``""`` where it is: ``"force_outside_acetabulum"``
        (the force points at or beyond the rim) or ``"weight_bearing_area_too_small"``
        (ϑ_F < :data:`MIN_FUNCTIONAL_ANGLE_DEG`).
    """

    pole: FloatArray
    pole_theta: FloatArray
    pole_phi: FloatArray
    theta_a: FloatArray
    p0: FloatArray
    p_max: FloatArray
    gradient_index: FloatArray
    functional_angle: FloatArray
    pole_in_weight_bearing_area: BoolArray
    valid: BoolArray
    reason: NDArray[np.str_]


def pole_angles(pole_model: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Signed angle from the vertical (positive lateral) and anatomical azimuth of a
    model-frame direction [rad]."""
    u = model_to_anatomical(pole_model)
    # atan2 of the two parts, not arccos of one: accurate at the vertical too.
    polar = np.arctan2(np.hypot(u[..., 0], u[..., 1]), u[..., 2])
    phi = np.mod(np.arctan2(u[..., 1], u[..., 0]), 2 * np.pi)
    lateral = u[..., 0] < 0
    return np.where(lateral, polar, -polar), phi


OUTSIDE = "force_outside_acetabulum"
TOO_SMALL = "weight_bearing_area_too_small"


def _validity(R, eps, functional_angle, limit=MIN_FUNCTIONAL_ANGLE):
    """Validity of the contact-stress model and the reason where it fails.

    The force must point into the hemisphere (R > 0, ε = π/2 − ϑ_Ra > 0) and the
    weight-bearing area must not be smaller than ϑ_F = ``limit`` [rad].
    """
    into = (R > 0) & (eps > 0)
    valid = into & (functional_angle >= limit)
    reason = np.where(valid, "", np.where(into, TOO_SMALL, OUTSIDE))
    return valid, reason


def _deg(angle: float) -> str:
    """An angle [rad] in degrees for a message: two decimals, or two digits if tiny."""
    d = float(np.degrees(angle))
    return f"{d:.2f}" if abs(d) >= 0.01 else f"{d:.2g}"


def _domain_error(reason: str, eps: float, functional_angle: float, frontal: bool,
                  where: str, limit: float) -> ModelDomainError:
    """The explanation of one refused hip (ε and ϑ_F in rad)."""
    if reason == OUTSIDE:
        return ModelDomainError(
            OUTSIDE,
            "outside the contact-stress model's validity: the resultant force points at "
            "or beyond the acetabular rim, so the hemisphere cannot carry it "
            f"(ϑCE + ϑR ≤ 0°){where}",
        )
    sum_ = f", ϑCE + ϑR = {_deg(eps)}°" if frontal else ""
    return ModelDomainError(
        TOO_SMALL,
        "outside the contact-stress model's validity: the weight-bearing area is too "
        f"small for the model (functional angle ϑ_F = {_deg(functional_angle)}°, "
        f"below the limit of {np.degrees(limit):g}°; the resultant force points "
        f"only {_deg(eps)}° inside the acetabular rim{sum_}){where}. The cosine "
        "model treats the cartilage as a thin layer, which a band this narrow is not; "
        "dysplastic hips average ϑ_F = 66.8° (Mavčič et al. 2002)",
    )


def _raise_first(valid, reason, eps, functional_angle, frontal, limit):
    """Raise the explanation of the first hip that is not valid, if any; ``frontal``
    (per hip or for all) says whether ε is ϑCE + ϑR."""
    bad = np.flatnonzero(~np.ravel(valid))
    if bad.size == 0:
        return
    i = int(bad[0])
    where = f" for hip {i}" if np.size(valid) > 1 else ""
    in_plane = bool(np.ravel(np.broadcast_to(frontal, np.shape(valid)))[i])
    raise _domain_error(str(np.ravel(reason)[i]), float(np.ravel(eps)[i]),
                        float(np.ravel(functional_angle)[i]), in_plane, where, limit)


def contact_stress(
    R: ArrayLike,
    theta_ce: ArrayLike,
    r: ArrayLike,
    *,
    strict: bool = True,
    min_functional_angle: float = MIN_FUNCTIONAL_ANGLE,
) -> StressResult:
    """Contact stress for a resultant force of any direction (§3.1-3.3).

    Parameters
    ----------
    R : array_like, shape (..., 3)
        Hip joint resultant force acting on the femoral head, model frame (x down,
        y posterior, z medial) [N, or W_B for normalised results].
    theta_ce : array_like
        Centre-edge angle of Wiberg ϑCE [rad].
    r : array_like
        Radius of the femoral head [m].
    strict : bool, optional
        Raise :class:`~hipmodel.validation.ModelDomainError` for a force that the
        acetabular hemisphere cannot carry (pointing at or beyond its rim) or a
        weight-bearing area below ``min_functional_angle``; if false, return NaN there,
        with ``valid`` false and the ``reason``.
    min_functional_angle : float, optional
        Smallest functional angle ϑ_F of the weight-bearing area given a result [rad],
        by default :data:`MIN_FUNCTIONAL_ANGLE` (10°). Lower it only to study the
        model itself: the numbers stay accurate down to ε ~ 1e-300, but below 10° they
        no longer describe a hip.

    Returns
    -------
    StressResult

    Notes
    -----
    The acetabulum carries −R; it is expressed in the acetabular frame of
    :func:`hipmodel.geometry.acetabular_frame` (axis ``(−sin ϑCE, 0, cos ϑCE)``), which
    gives ϑ_Ra and φ_Ra, and :func:`acetabular_stress` does the rest. In the frontal
    plane ``ϑ_Ra = 90° − ϑCE − ϑR`` and ``Θ = Θ_a − 90° + ϑCE``. ϑ_Ra and its
    complement ε (the angle of the load above the plane of the rim) are both taken by
    atan2 of the axial and the transverse components, so that neither cancels.
    """
    R = np.asarray(R, dtype=float)
    theta_ce = np.asarray(theta_ce, dtype=float)
    r = np.asarray(r, dtype=float)
    check_range("ce_deg", theta_ce)
    check_range("r_mm", r)
    frame = acetabular_frame(theta_ce)
    mag = np.linalg.norm(R, axis=-1)
    load = -R / np.where(mag > 0, mag, 1.0)[..., None]
    la = np.einsum("...ij,...j->...i", frame, load)
    transverse = np.hypot(la[..., 0], la[..., 1])
    theta_ra = np.arctan2(transverse, la[..., 2])
    eps = np.arctan2(la[..., 2], transverse)
    phi_ra = np.arctan2(la[..., 1], la[..., 0])
    into = (mag > 0) & (eps > 0)
    acs = acetabular_stress(mag, np.where(into, theta_ra, np.nan), phi_ra, r,
                            complement=np.where(into, eps, np.nan))
    valid, reason = _validity(mag, eps, acs.functional_angle, min_functional_angle)
    if strict:
        # A force without a y part lies in the frontal plane, where ε = ϑCE + ϑR.
        _raise_first(valid, reason, eps, acs.functional_angle, R[..., 1] == 0,
                     min_functional_angle)
    ta = np.where(valid, acs.theta_a, np.nan)
    st, ct = np.sin(ta), np.cos(ta)
    pole_a = np.stack([st * np.cos(acs.phi_a), st * np.sin(acs.phi_a), ct], -1)
    pole = np.einsum("...ji,...j->...i", frame, pole_a)
    theta, phi = pole_angles(pole)
    return StressResult(
        pole=pole,
        pole_theta=theta,
        pole_phi=phi,
        theta_a=ta,
        p0=np.where(valid, acs.p0, np.nan),
        p_max=np.where(valid, acs.p_max, np.nan),
        gradient_index=np.where(valid, acs.gradient_index, np.nan),
        functional_angle=np.where(valid, acs.functional_angle, np.nan),
        pole_in_weight_bearing_area=ta <= np.pi / 2,
        valid=valid,
        reason=reason,
    )


def frontal_force(R: ArrayLike, theta_r: ArrayLike) -> FloatArray:
    """Model-frame vector of a force of magnitude R in the frontal plane, inclined by
    ϑR from the vertical (positive laterally): ``R (cos ϑR, 0, −sin ϑR)``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(theta_r, dtype=float)
    return np.stack(np.broadcast_arrays(R * np.cos(t), 0.0 * R * t, -R * np.sin(t)), -1)


def contact_stress_frontal(
    R: ArrayLike,
    theta_r: ArrayLike,
    theta_ce: ArrayLike,
    r: ArrayLike,
    *,
    strict: bool = True,
    min_functional_angle: float = MIN_FUNCTIONAL_ANGLE,
) -> StressResult:
    """HIPSTRESS contact stress for a resultant force in the frontal plane (§3.2).

    Parameters
    ----------
    R : array_like
        Magnitude of the resultant force [N, or W_B].
    theta_r : array_like
        Inclination of R from the vertical, positive laterally ϑR [rad].
    theta_ce : array_like
        Centre-edge angle ϑCE [rad].
    r : array_like
        Femoral head radius [m].
    strict, min_functional_angle : optional
        See :func:`contact_stress`.

    Returns
    -------
    StressResult

    Notes
    -----
    The same solution as :func:`contact_stress` (which is tested against this one),
    written in the frontal plane so that populations of hips need no 3-D frames:
    ``ϑ_Ra = 90° − ϑCE − ϑR`` (negative: the load lies medial of the axis, azimuth π),
    ``Θ = Θ_a − 90° + ϑCE``. The complement ε = 90° − |ϑ_Ra| that governs the rim
    limit is formed from its parts, ``ε = ϑCE + ϑR`` (or ``180° − ϑCE − ϑR`` medially,
    with π carried in two parts), never as ``90° − ϑ_Ra``: that difference would cancel
    as ϑCE + ϑR → 0.

    Examples
    --------
    Hip A of Daniel 2004 (Tab. 5.5) from the published R/W_B = 2.78, ϑR = 7.29°:

    >>> s = contact_stress_frontal(2.78, np.radians(7.29), np.radians(32.0), 0.0225)
    >>> round(float(s.p_max)), round(float(np.degrees(s.pole_theta)), 2)
    (3596, 16.66)
    """
    R, theta_r, theta_ce, r = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (R, theta_r, theta_ce, r))
    )
    check_range("ce_deg", theta_ce)
    check_range("r_mm", r)
    signed = np.pi / 2 - theta_ce - theta_r
    theta_ra = np.abs(signed)
    eps = _frontal_complement(theta_ce, theta_r, signed)
    into = (R > 0) & (eps > 0)
    acs = acetabular_stress(R, np.where(into, theta_ra, np.nan), 0.0, r,
                            complement=np.where(into, eps, np.nan))
    valid, reason = _validity(R, eps, acs.functional_angle, min_functional_angle)
    if strict:
        _raise_first(valid, reason, eps, acs.functional_angle, True, min_functional_angle)
    ta = np.where(valid, acs.theta_a, np.nan)
    side = np.where(signed >= 0, 1.0, -1.0)
    theta = side * ta - np.pi / 2 + theta_ce
    pole = np.stack([-np.cos(theta), np.where(valid, 0.0, np.nan), -np.sin(theta)], -1)
    return StressResult(
        pole=pole,
        pole_theta=theta,
        pole_phi=np.where(theta > 0, np.pi, 0.0),
        theta_a=ta,
        p0=np.where(valid, acs.p0, np.nan),
        p_max=np.where(valid, acs.p_max, np.nan),
        gradient_index=np.where(valid, acs.gradient_index, np.nan),
        functional_angle=np.where(valid, acs.functional_angle, np.nan),
        pole_in_weight_bearing_area=ta <= np.pi / 2,
        valid=valid,
        reason=reason,
    )


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def pelvic_to_acetabular(F: ArrayLike, beta: float, gamma: float) -> FloatArray:
    """Take a measured force from the pelvic frame of Bergmann 2001 to the acetabular
    frame (§3.4).

    Parameters
    ----------
    F : array_like, shape (..., 3)
        Force in the pelvic frame (x medial, y anterior, z superior) [any unit, e.g.
        % body weight].
    beta : float
        First rotation, about x [rad]; 49.4° for a normal hip, 10° for a dysplastic
        one in the published scripts.
    gamma : float
        Second rotation, about z [rad]; 70.3° in the published scripts.

    Returns
    -------
    ndarray, shape (..., 3)
        Components in the acetabular frame of §3.1, the third along the axis of
        symmetry.

    Notes
    -----
    The specification names the two rotations but not which axis of the rotated frame
    is the axis of symmetry. We take ``w = Rz(γ) Rx(β) F`` and the rotated x axis as
    the axis (components returned cyclically as ``(w_y, w_z, w_x)``, still
    right-handed): it is the only reading in which the published dysplastic angle
    (β = 10°) loads the rim more than the normal one, as the published maxima say
    (walking downstairs 2006 vs 8448 m⁻²).
    """
    M = _rot_z(gamma) @ _rot_x(beta)
    w = np.asarray(F, dtype=float) @ M.T
    return w[..., [1, 2, 0]]


def measured_force_stress(
    F: ArrayLike, beta: float, gamma: float, r: ArrayLike
) -> AcetabularStress:
    """Contact stress for a force measured in the pelvic frame (§3.4).

    Parameters
    ----------
    F : array_like, shape (..., 3)
        Force acting on the femoral head in the pelvic frame (x medial, y anterior,
        z superior) [N, or W_B].
    beta, gamma : float
        Orientation of the acetabulum, see :func:`pelvic_to_acetabular` [rad].
    r : array_like
        Radius of the articular sphere [m].

    Returns
    -------
    AcetabularStress
        NaN where the load points at or beyond the rim, or where the weight-bearing
        area is below :data:`MIN_FUNCTIONAL_ANGLE_DEG` (the same limit as
        :func:`contact_stress`).
    """
    load = pelvic_to_acetabular(-np.asarray(F, dtype=float), beta, gamma)
    mag = np.linalg.norm(load, axis=-1)
    transverse = np.hypot(load[..., 0], load[..., 1])
    eps = np.arctan2(load[..., 2], transverse)  # above the plane of the rim
    into = (mag > 0) & (eps > 0)
    theta_ra = np.where(into, np.arctan2(transverse, load[..., 2]), np.nan)
    phi_ra = np.arctan2(load[..., 1], load[..., 0])
    acs = acetabular_stress(mag, theta_ra, phi_ra, r, complement=np.where(into, eps, np.nan))
    valid, _ = _validity(mag, eps, acs.functional_angle)
    return AcetabularStress(*(np.where(valid, getattr(acs, f), np.nan) if f != "phi_a"
                              else acs.phi_a for f in AcetabularStress.__dataclass_fields__))


def hemisphere_load(pole_a: ArrayLike) -> FloatArray:
    """Closed form of ``∫ max(0, n·P) n dΩ`` over the acetabular hemisphere [sr].

    Parameters
    ----------
    pole_a : array_like, shape (..., 3)
        Unit pole P in the acetabular frame (axis = z).

    Returns
    -------
    ndarray, shape (..., 3)
        ``(2/3) [(π − Θ + sin Θ cos Θ) P + sin²Θ u]`` with Θ the polar angle of P and
        u the unit vector perpendicular to P, in the plane of P and the axis, towards
        the axis; ``R = p0 r² ×`` this (the vector form of §3.1).
    """
    P = np.asarray(pole_a, dtype=float)
    ct = np.clip(P[..., 2], -1.0, 1.0)
    rho = np.hypot(P[..., 0], P[..., 1])
    # π − Θ by atan2 (accurate at both ends), and d = π − Θ + sin Θ cos Θ from it by
    # the series of _d_of_u: it cancels as the pole nears −axis, i.e. a tiny area.
    comp = np.arctan2(rho, -ct)
    st = np.sin(comp)
    d = _d_of_u(comp, st, np.cos(comp))
    safe = np.where(rho > 0, rho, 1.0)
    cphi = np.where(rho > 0, P[..., 0] / safe, 1.0)
    sphi = np.where(rho > 0, P[..., 1] / safe, 0.0)
    u = np.stack([-ct * cphi, -ct * sphi, st], -1)
    return (2.0 / 3.0) * (d[..., None] * P + (st**2)[..., None] * u)


def stress_field(
    points: ArrayLike,
    pole: ArrayLike,
    p0: ArrayLike,
    axis: ArrayLike,
    *,
    cap_centre: ArrayLike | None = None,
    cap_radius: float = 0.0,
) -> FloatArray:
    """Contact stress at points of the articular sphere (§3.3).

    Parameters
    ----------
    points : array_like, shape (n, 3)
        Unit vectors from the head centre (any frame, the same for all arguments).
    pole : array_like, shape (3,)
        Unit vector to the stress pole.
    p0 : float
        Stress at the pole [Pa, or m⁻²].
    axis : array_like, shape (3,)
        Acetabular axis of symmetry; points with ``u·axis < 0`` are not loaded.
    cap_centre : array_like, shape (3,), optional
        Centre of a non-weight-bearing (necrotic) cap.
    cap_radius : float, optional
        Angular radius of that cap [rad].

    Returns
    -------
    ndarray, shape (n,)
        ``p0 max(0, u·P)`` on the acetabular hemisphere outside the cap, else 0.
    """
    u = np.asarray(points, dtype=float)
    p = float(np.asarray(p0)) * np.maximum(0.0, u @ np.asarray(pole, dtype=float))
    p = np.where(u @ np.asarray(axis, dtype=float) >= 0.0, p, 0.0)
    if cap_centre is not None and cap_radius > 0:
        inside = u @ np.asarray(cap_centre, dtype=float) > np.cos(cap_radius)
        p = np.where(inside, 0.0, p)
    return p
