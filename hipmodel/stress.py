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
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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


def pole_angle(theta_ra: ArrayLike, *, tol: float = 1e-10, max_iter: int = 60) -> FloatArray:
    """Polar angle Θ_a of the stress pole from the acetabular axis (§3.1).

    Solves ``tan(Θ_a − ϑ_Ra) = sin²Θ_a / (π − Θ_a + sin Θ_a cos Θ_a)`` on
    ``(ϑ_Ra, ϑ_Ra + π/2)`` by a safeguarded Newton iteration, vectorised: the start
    comes from a cubic Hermite table of the root, a step that leaves the bracket is
    replaced by bisection, the bracket shrinks with the sign of the residual, and only
    the hips not yet converged are iterated again.

    Parameters
    ----------
    theta_ra : array_like
        Angle between the load carried by the acetabulum and its axis of symmetry,
        ``0 ≤ ϑ_Ra < π/2`` [rad].
    tol : float, optional
        Convergence threshold on the Newton step [rad]; the residual of g itself is
        limited to ~1e-12 by round-off.
    max_iter : int, optional
        Iteration limit; the bisection fallback halves the bracket each time.

    Returns
    -------
    ndarray
        Θ_a [rad]; NaN where ``ϑ_Ra`` is outside ``[0, π/2)``.

    Examples
    --------
    >>> round(float(np.degrees(pole_angle(np.radians(50.71)))), 2)
    74.66
    """
    tr = np.asarray(theta_ra, dtype=float)
    shape = tr.shape
    tr = tr.ravel()
    ok = (tr >= 0.0) & (tr < np.pi / 2)
    t = np.where(ok, tr, 0.25)
    st, ct = np.sin(t), np.cos(t)
    x0 = _table(t)
    x, lo, hi = _newton(x0, t, st, ct, t, t + np.pi / 2)
    # Hips whose first step was not negligible (only within ~1e-4 rad of ϑ_Ra = π/2,
    # where the root is ill-conditioned) are iterated again on their own, so a hip's
    # result does not depend on its batch.
    todo = np.flatnonzero(np.abs(x - x0) >= tol)
    for _ in range(max_iter):
        if todo.size == 0:
            break
        xi, lo_i, hi_i = _newton(x[todo], t[todo], st[todo], ct[todo], lo[todo], hi[todo])
        step = np.abs(xi - x[todo])
        x[todo], lo[todo], hi[todo] = xi, lo_i, hi_i
        todo = todo[step >= tol]
    # ϑ_Ra = 0 is the symmetric case: the pole is on the axis; elsewhere keep the
    # round-off slack of the last step inside the bracket.
    x = np.where(t == 0.0, 0.0, np.clip(x, t, t + np.pi / 2))
    return np.where(ok, x, np.nan).reshape(shape)


@dataclass(frozen=True)
class AcetabularStress:
    """Stress pole and peak in the acetabular frame (§3.1).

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
    """

    theta_a: FloatArray
    phi_a: FloatArray
    p0: FloatArray
    p_max: FloatArray


def acetabular_stress(
    R: ArrayLike, theta_ra: ArrayLike, phi_ra: ArrayLike, r: ArrayLike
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

    Returns
    -------
    AcetabularStress

    Notes
    -----
    ``p0 = 3 R cos(Θ_a − ϑ_Ra) / (2 r² (π − Θ_a + sin Θ_a cos Θ_a))`` (Daniel 2004,
    Eq. 4.46); the peak is ``p0`` if ``Θ_a ≤ π/2`` else ``p0 cos(Θ_a − π/2)``, at the
    rim.
    """
    R = np.asarray(R, dtype=float)
    r = np.asarray(r, dtype=float)
    tr = np.asarray(theta_ra, dtype=float)
    ta = pole_angle(tr)
    d = np.pi - ta + np.sin(ta) * np.cos(ta)
    p0 = 3.0 * R * np.cos(ta - tr) / (2.0 * r**2 * d)
    pmax = np.where(ta <= np.pi / 2, p0, p0 * np.cos(ta - np.pi / 2))
    return AcetabularStress(
        ta, np.asarray(phi_ra, dtype=float) + 0.0 * ta, np.asarray(p0), np.asarray(pmax)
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


def pole_angles(pole_model: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Signed angle from the vertical (positive lateral) and anatomical azimuth of a
    model-frame direction [rad]."""
    u = model_to_anatomical(pole_model)
    polar = np.arccos(np.clip(u[..., 2], -1.0, 1.0))
    phi = np.mod(np.arctan2(u[..., 1], u[..., 0]), 2 * np.pi)
    lateral = u[..., 0] < 0
    return np.where(lateral, polar, -polar), phi


def _indices(p0, theta_a, r):
    # G_p = −(p0/r) sin(ϑCE − Θ) and ϑ_F = 90° + ϑCE − Θ (Daniel 2004, Eqs. 5.1-5.2)
    # written with ϑCE − Θ = 90° − Θ_a, which holds for any direction of R.
    return -(p0 / r) * np.cos(theta_a), np.pi - theta_a


def contact_stress(
    R: ArrayLike, theta_ce: ArrayLike, r: ArrayLike, *, strict: bool = True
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
        acetabular hemisphere cannot carry (pointing at or beyond its rim); if false,
        return NaN there.

    Returns
    -------
    StressResult

    Notes
    -----
    The acetabulum carries −R; it is expressed in the acetabular frame of
    :func:`hipmodel.geometry.acetabular_frame` (axis ``(−sin ϑCE, 0, cos ϑCE)``), which
    gives ϑ_Ra and φ_Ra, and :func:`acetabular_stress` does the rest. In the frontal
    plane ``ϑ_Ra = 90° − ϑCE − ϑR`` and ``Θ = Θ_a − 90° + ϑCE``.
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
    theta_ra = np.arccos(np.clip(la[..., 2], -1.0, 1.0))
    phi_ra = np.arctan2(la[..., 1], la[..., 0])
    valid = (mag > 0) & (theta_ra < np.pi / 2 - 1e-9)
    if strict and not valid.all():
        raise ModelDomainError(
            "force_outside_acetabulum",
            "outside the contact-stress model's validity: the resultant force points at "
            "or beyond the acetabular rim, so the hemisphere cannot carry it "
            "(ϑCE + ϑR ≤ 0°)",
        )
    acs = acetabular_stress(mag, np.where(valid, theta_ra, np.nan), phi_ra, r)
    st, ct = np.sin(acs.theta_a), np.cos(acs.theta_a)
    pole_a = np.stack([st * np.cos(acs.phi_a), st * np.sin(acs.phi_a), ct], -1)
    pole = np.einsum("...ji,...j->...i", frame, pole_a)
    theta, phi = pole_angles(pole)
    gp, tf = _indices(acs.p0, acs.theta_a, r)
    return StressResult(
        pole=pole,
        pole_theta=theta,
        pole_phi=phi,
        theta_a=acs.theta_a,
        p0=acs.p0,
        p_max=acs.p_max,
        gradient_index=gp,
        functional_angle=tf,
        pole_in_weight_bearing_area=acs.theta_a <= np.pi / 2,
        valid=valid,
    )


def frontal_force(R: ArrayLike, theta_r: ArrayLike) -> FloatArray:
    """Model-frame vector of a force of magnitude R in the frontal plane, inclined by
    ϑR from the vertical (positive laterally): ``R (cos ϑR, 0, −sin ϑR)``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(theta_r, dtype=float)
    return np.stack(np.broadcast_arrays(R * np.cos(t), 0.0 * R * t, -R * np.sin(t)), -1)


def contact_stress_frontal(
    R: ArrayLike, theta_r: ArrayLike, theta_ce: ArrayLike, r: ArrayLike, *, strict: bool = True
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
    strict : bool, optional
        See :func:`contact_stress`.

    Returns
    -------
    StressResult

    Notes
    -----
    The same solution as :func:`contact_stress` (which is tested against this one),
    written in the frontal plane so that populations of hips need no 3-D frames:
    ``ϑ_Ra = 90° − ϑCE − ϑR`` (negative: the load lies medial of the axis, azimuth π),
    ``Θ = Θ_a − 90° + ϑCE``.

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
    valid = (R > 0) & (theta_ce + theta_r > 1e-9) & (theta_ra < np.pi / 2 - 1e-9)
    if strict and not valid.all():
        raise ModelDomainError(
            "force_outside_acetabulum",
            "outside the contact-stress model's validity: the resultant force points at "
            "or beyond the acetabular rim, so the hemisphere cannot carry it "
            "(ϑCE + ϑR ≤ 0°)",
        )
    acs = acetabular_stress(R, np.where(valid, theta_ra, np.nan), 0.0, r)
    side = np.where(signed >= 0, 1.0, -1.0)
    theta = side * acs.theta_a - np.pi / 2 + theta_ce
    pole = np.stack([-np.cos(theta), np.zeros_like(theta), -np.sin(theta)], -1)
    gp, tf = _indices(acs.p0, acs.theta_a, r)
    return StressResult(
        pole=pole,
        pole_theta=theta,
        pole_phi=np.where(theta > 0, np.pi, 0.0),
        theta_a=acs.theta_a,
        p0=acs.p0,
        p_max=acs.p_max,
        gradient_index=gp,
        functional_angle=tf,
        pole_in_weight_bearing_area=acs.theta_a <= np.pi / 2,
        valid=valid,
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
        NaN where the load points at or beyond the rim.
    """
    load = pelvic_to_acetabular(-np.asarray(F, dtype=float), beta, gamma)
    mag = np.linalg.norm(load, axis=-1)
    theta_ra = np.arccos(np.clip(load[..., 2] / mag, -1.0, 1.0))
    phi_ra = np.arctan2(load[..., 1], load[..., 0])
    theta_ra = np.where(theta_ra < np.pi / 2, theta_ra, np.nan)
    return acetabular_stress(mag, theta_ra, phi_ra, r)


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
    th = np.arccos(ct)
    st = np.sin(th)
    rho = np.hypot(P[..., 0], P[..., 1])
    safe = np.where(rho > 0, rho, 1.0)
    cphi = np.where(rho > 0, P[..., 0] / safe, 1.0)
    sphi = np.where(rho > 0, P[..., 1] / safe, 0.0)
    u = np.stack([-ct * cphi, -ct * sphi, st], -1)
    d = np.pi - th + st * ct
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
