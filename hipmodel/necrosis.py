"""Contact stress with avascular necrosis: a collapsed, non-weight-bearing cap.

Within the necrotic cap of the femoral head the stress is zero, so the load is carried
by the intact weight-bearing area less the cap (docs/models.md §4):
``R = p0 r² [∫_A max(0, n·P) n dΩ − ∫_cap (n·P) n dΩ]``. Both integrals are closed
form; the pole direction P solves two direction equations and p0 follows from the
magnitude. :func:`necrosis_stress_numerical` solves the same problem by direct
quadrature over a sphere grid and serves as an independent check.

Angles of the cap are given in the anatomical frame of the necrosis model: polar angle
ϑN from the vertical and azimuth φN with 0° medial, 90° anterior, 180° lateral.

References
----------
.. [1] Daniel M, Iglič A, Kralj-Iglič V (2006). Hip contact stress during normal and
   staircase walking: the influence of acetabular anteversion angle and lateral
   coverage of the acetabulum. J Appl Biomech.
.. [2] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, §4.4 (necrosis of the femoral head), Tab. 5.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.geometry import (
    acetabular_frame,
    anatomical_to_model,
    sphere_grid,
    unit_from_angles,
)
from hipmodel.stress import StressResult, contact_stress, hemisphere_load, pole_angles
from hipmodel.validation import ModelDomainError, check_range

__all__ = [
    "NecrosisResult",
    "cap_load",
    "cap_peak",
    "cap_pole",
    "quadrature_peak",
    "necrosis_stress",
    "necrosis_stress_numerical",
    "cap_direction",
]

FloatArray = NDArray[np.float64]
_EPS = 1e-9
#: Beyond this [rad] the quadrature's pole (error < 0.01°) decides that the cap crosses
#: the border of the loaded area; closer to it the closed form decides.
_ROUGH_MARGIN = np.radians(1.0)


@dataclass(frozen=True)
class NecrosisResult:
    """Contact stress with a necrotic cap.

    Attributes
    ----------
    stress : StressResult or None
        Pole, p0, peak and indices as for the intact hip (None when not valid).
    valid : bool
        False when the case is outside the closed form's validity.
    reason : str or None
        Code of the violated condition: ``"cap_beyond_lateral_rim"``,
        ``"cap_crosses_medial_border"`` or ``"no_solution"``.
    message : str or None
        Human explanation.
    pole_in_cap : bool
        Whether the stress pole lies inside the necrotic cap (the peak is then on the
        cap border).
    """

    stress: StressResult | None
    valid: bool
    reason: str | None = None
    message: str | None = None
    pole_in_cap: bool = False


def cap_direction(theta_n: float, phi_n: float, theta_ce: float) -> FloatArray:
    """Centre of the cap as a unit vector in the acetabular frame of ϑCE."""
    u_model = anatomical_to_model(unit_from_angles(theta_n, phi_n))
    return acetabular_frame(theta_ce) @ u_model


def cap_load(cap_centre: ArrayLike, cap_radius: float) -> FloatArray:
    """Closed-form matrix of the cap integral, ``∫_cap n nᵀ dΩ`` (§4).

    Parameters
    ----------
    cap_centre : array_like, shape (3,)
        Unit vector of the cap centre (any frame).
    cap_radius : float
        Angular radius ϑ0 [rad].

    Returns
    -------
    ndarray, shape (3, 3)
        M such that ``∫_cap (n·P) n dΩ = M P`` for any P with ``n·P > 0`` on the cap.

    Notes
    -----
    In the frame with the cap centre as pole the matrix is diagonal,
    ``π (cos³ϑ0/3 − cos ϑ0 + 2/3)`` twice and ``(2/3) π (1 − cos³ϑ0)`` (the
    R'_N components of §4 divided by p0 r²); here it is written frame-free as
    ``α (I − c cᵀ) + β c cᵀ``.
    """
    c = np.asarray(cap_centre, dtype=float)
    k = np.cos(cap_radius)
    # cos³ϑ0/3 − cos ϑ0 + 2/3 = (1 − k)²(2 + k)/3 and 1 − k³ = (1 − k)(1 + k + k²), with
    # 1 − k = 2 sin²(ϑ0/2): no cancellation for small caps (ϑ0 → 1°).
    one_minus_k = 2.0 * np.sin(0.5 * cap_radius) ** 2
    alpha = np.pi * one_minus_k**2 * (2.0 + k) / 3.0
    beta = (2.0 / 3.0) * np.pi * one_minus_k * (1.0 + k + k * k)
    cc = np.outer(c, c)
    return alpha * (np.eye(3) - cc) + beta * cc


def _tangent_basis(d):
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(d, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(d, t1)


def _solve_direction(load_fn, d, start, tol=1e-13, max_iter=60):
    """Find the unit pole P (acetabular frame) with ``load_fn(P) ∥ d`` by a damped
    Newton iteration on the two tangential components of ``load_fn(P)/|load_fn(P)|``."""
    t1, t2 = _tangent_basis(d)

    def residual(angles):
        P = unit_from_angles(angles[0], angles[1])
        F = load_fn(P)
        norm = np.linalg.norm(F)
        if not norm > 0.0:  # a pole that carries nothing: no direction to compare
            return np.array([np.nan, np.nan])
        f = F / norm
        return np.array([f @ t1, f @ t2])

    if not np.all(np.isfinite(start)):
        return None
    th = np.arccos(np.clip(start[2], -1, 1))
    ang = np.array([th, np.arctan2(start[1], start[0])])
    res = residual(ang)
    for _ in range(max_iter):
        if not np.all(np.isfinite(res)):
            return None
        if np.max(np.abs(res)) < tol:
            break
        h = 1e-7
        J = np.empty((2, 2))
        for k in range(2):
            e = np.zeros(2)
            e[k] = h
            J[:, k] = (residual(ang + e) - residual(ang - e)) / (2 * h)
        try:
            step = np.linalg.solve(J, -res)
        except np.linalg.LinAlgError:
            return None
        lam = 1.0
        while lam > 1e-4:  # backtracking keeps Newton from overshooting
            trial = ang + lam * step
            r_trial = residual(trial)
            if np.linalg.norm(r_trial) < np.linalg.norm(res):
                break
            lam *= 0.5
        ang, res = trial, r_trial
    if not np.max(np.abs(res)) <= 1e-9:  # NaN fails too
        return None
    return unit_from_angles(ang[0], ang[1])


def _angle(u, v):
    return float(np.arccos(np.clip(np.dot(u, v), -1.0, 1.0)))


def _finish(R_mag, r, P_a, F, frame, cap_c, cap_radius, p_max):
    p0 = R_mag / (r**2 * np.linalg.norm(F))
    rho = float(np.hypot(P_a[0], P_a[1]))
    theta_a = float(np.arctan2(rho, P_a[2]))
    tf = float(np.arctan2(rho, -P_a[2]))  # π − Θ_a without cancellation
    pole = frame.T @ P_a
    theta, phi = pole_angles(pole)
    gp = (p0 / r) * np.cos(tf)
    return StressResult(
        pole=pole,
        pole_theta=np.asarray(theta),
        pole_phi=np.asarray(phi),
        theta_a=np.asarray(theta_a),
        p0=np.asarray(p0),
        p_max=np.asarray(p_max(p0, theta_a)),
        gradient_index=np.asarray(gp),
        functional_angle=np.asarray(tf),
        pole_in_weight_bearing_area=np.asarray(theta_a <= np.pi / 2),
        valid=np.asarray(True),
        reason=np.asarray(""),
    )


def _check(theta_ce, r, theta_n, phi_n, cap_radius):
    check_range("ce_deg", theta_ce)
    check_range("r_mm", r)
    check_range("necrosis_theta_deg", theta_n)
    check_range("necrosis_phi_deg", phi_n)
    check_range("necrosis_size_deg", cap_radius)


def _invalid(reason: str, message: str, strict: bool) -> NecrosisResult:
    if strict:
        raise ModelDomainError(reason, message)
    return NecrosisResult(None, False, reason, message)


def _crosses_border(strict: bool) -> NecrosisResult:
    return _invalid(
        "cap_crosses_medial_border",
        "outside the necrosis model's validity: the necrotic cap crosses the border of "
        "the loaded area (part of it lies more than 90° from the stress pole)",
        strict,
    )


def cap_peak(pole_a: ArrayLike, cap_centre: ArrayLike, cap_radius: float, p0: float) -> float:
    """Peak stress with an unloaded cap inside the acetabular hemisphere (§4).

    Parameters
    ----------
    pole_a, cap_centre : array_like, shape (3,)
        Unit stress pole and cap centre, acetabular frame (axis = z).
    cap_radius : float
        Angular radius ϑ0 [rad].
    p0 : float
        Stress at the pole [Pa, or m⁻²].

    Returns
    -------
    float
        ``p0 cos(ϑ0 − ∠(P, cap))`` on the cap border when the pole lies in the cap,
        ``p0 cos(Θ_a − π/2)`` on the rim when the pole lies beyond it, else ``p0``.
    """
    P = np.asarray(pole_a, dtype=float)
    c = np.asarray(cap_centre, dtype=float)
    ang = _angle(c, P)
    if ang < cap_radius:
        return float(p0 * np.cos(cap_radius - ang))
    theta_a = float(np.arctan2(np.hypot(P[0], P[1]), P[2]))
    if theta_a > np.pi / 2:
        return float(p0 * np.cos(theta_a - np.pi / 2))
    return float(p0)


def cap_pole(
    d: ArrayLike, cap_centre: ArrayLike, cap_radius: float, start: ArrayLike
) -> tuple[FloatArray | None, str | None]:
    """Stress pole with an unloaded cap, closed form, in the acetabular frame (§4).

    Frame-free core of :func:`necrosis_stress`, shared by the cup with a hole
    (:mod:`hipmodel.cup`): it solves the two direction equations
    ``(H(P) − M P) ∥ d``, H the hemisphere load of §3.1 (:func:`~hipmodel.stress.
    hemisphere_load`) and M the cap matrix of :func:`cap_load`.

    Parameters
    ----------
    d : array_like, shape (3,)
        Unit direction of the load carried by the acetabulum, acetabular frame.
    cap_centre : array_like, shape (3,)
        Unit centre of the cap, acetabular frame; the cap must lie on the hemisphere.
    cap_radius : float
        Angular radius ϑ0 [rad].
    start : array_like, shape (3,)
        Start of the Newton iteration (the intact pole, or a neighbour's pole).

    Returns
    -------
    pole : ndarray, shape (3,) or None
        Unit pole P, acetabular frame (None when not valid).
    reason : str or None
        ``"cap_crosses_medial_border"`` (no pole keeps the whole cap within π/2 of it,
        so the closed form does not hold) or ``"no_solution"``; None when solved.
    """
    d = np.asarray(d, dtype=float)
    c = np.asarray(cap_centre, dtype=float)
    start = np.asarray(start, dtype=float)
    M = cap_load(c, cap_radius)

    def load(P):
        return hemisphere_load(P) - M @ P

    def crosses(P):
        return _angle(c, P) + cap_radius > np.pi / 2 + _EPS

    # The true pole is unique (the load is the gradient of a convex energy of the head's
    # displacement), and a root of the closed form inside its validity is it: Newton
    # from the caller's start finds it in a few steps when there is one. But the closed
    # form also has roots outside its validity (the cap across the border), and none at
    # all when no pole keeps the whole cap in the loaded area (dysplastic hips with a
    # medial cap), where Newton would wander for its whole budget — hence the short
    # budget here. Otherwise a quadrature of the general integral, which needs no
    # validity (the hemisphere closed form less a grid on the cap alone, about a
    # millisecond), refuses a cap clearly across the border at once, or else gives the
    # closed form a better start.
    P_a = _solve_direction(load, d, start, max_iter=12)
    if P_a is not None and not crosses(P_a):
        return P_a, None
    rough = _solve_direction(_cap_quadrature_load(c, cap_radius), d, start)
    if rough is None:
        if P_a is None:
            return None, "no_solution"
        return None, "cap_crosses_medial_border"
    gap = _angle(c, rough) + cap_radius - np.pi / 2  # > 0: the rough cap crosses
    if gap > _ROUGH_MARGIN:
        return None, "cap_crosses_medial_border"
    P_a = _solve_direction(load, d, rough)
    if P_a is None or crosses(P_a):  # a start that misleads Newton: the caller's
        P_b = _solve_direction(load, d, start)
        if P_b is not None and not crosses(P_b):
            P_a = P_b
    if P_a is None or crosses(P_a):
        return None, "cap_crosses_medial_border" if gap > -_ROUGH_MARGIN else "no_solution"
    return P_a, None


def _cap_quadrature_load(c, cap_radius, n_theta=60, n_phi=120):
    """``P ↦ H(P) − ∫_cap max(0, n·P) n dΩ``: the general load with a cap on the
    hemisphere, closed form for the hemisphere and a polar midpoint grid about the cap
    centre for the cap alone (cells ϑ0/60 wide), so that it holds whatever part of the
    cap is loaded — and costs a tenth of a grid over the whole hemisphere."""
    t1, t2 = _tangent_basis(c)
    loc, w = sphere_grid(n_theta, n_phi, cap_radius)
    pts = loc @ np.stack([t1, t2, c])
    wn = pts * w[:, None]

    def load(P):
        return hemisphere_load(P) - np.maximum(0.0, pts @ P) @ wn

    return load


def _quadrature_pole(d, c, cap_radius, start, n_theta, n_phi, tol=1e-12):
    """Pole of the general integral ``∫ max(0, n·P) n dΩ`` over the hemisphere less the
    cap on a midpoint grid aligned with the axis (acetabular frame); with the grid
    points and the load function. The pole is None when Newton finds none."""
    pts, w = sphere_grid(n_theta, n_phi, np.pi / 2)
    keep = pts @ c <= np.cos(cap_radius) if cap_radius > 0 else np.ones(len(w), bool)
    pts, w = pts[keep], w[keep]
    wn = pts * w[:, None]

    def load(P):
        return np.maximum(0.0, pts @ P) @ wn

    return _solve_direction(load, d, start, tol=tol), load, pts


def quadrature_peak(pole_a: ArrayLike, cap_centre: ArrayLike, cap_radius: float,
                    pts: ArrayLike) -> float:
    """Largest ``cos ν`` (ν from the pole) over the loaded surface, sampled: grid points
    ``pts``, the pole, the rim and the cap border (20000 points each), for the oracles."""
    P_a = np.asarray(pole_a, dtype=float)
    c = np.asarray(cap_centre, dtype=float)
    s = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    rim = np.stack([np.cos(s), np.sin(s), np.zeros_like(s)], -1)
    cands = [np.asarray(pts, dtype=float), P_a[None, :], rim]
    if cap_radius > 0:
        t1, t2 = _tangent_basis(c)
        border = (
            np.cos(cap_radius) * c[None, :]
            + np.sin(cap_radius) * (np.cos(s)[:, None] * t1 + np.sin(s)[:, None] * t2)
        )
        cands.append(border)
    allc = np.concatenate(cands)
    allowed = (allc[:, 2] >= -1e-12) & (
        (allc @ c <= np.cos(cap_radius) + 1e-12) if cap_radius > 0 else True
    )
    return float(np.max(np.where(allowed, allc @ P_a, -np.inf)))


def necrosis_stress(
    R: ArrayLike,
    theta_ce: float,
    r: float,
    theta_n: float,
    phi_n: float,
    cap_radius: float,
    *,
    strict: bool = False,
) -> NecrosisResult:
    """Contact stress of a hip with a necrotic cap, closed form (§4).

    Parameters
    ----------
    R : array_like, shape (3,)
        Resultant force on the femoral head, model frame [N, or W_B].
    theta_ce : float
        Centre-edge angle ϑCE [rad].
    r : float
        Femoral head radius [m].
    theta_n : float
        Polar angle of the cap centre from the vertical ϑN [rad].
    phi_n : float
        Azimuth of the cap centre φN, 0 medial, π/2 anterior, π lateral [rad].
    cap_radius : float
        Angular radius of the cap ϑ0 [rad].
    strict : bool, optional
        Raise :class:`~hipmodel.validation.ModelDomainError` for a case outside the
        validity instead of returning ``valid=False``.

    Returns
    -------
    NecrosisResult

    Notes
    -----
    The closed form holds while the whole cap lies in the loaded area: inside the
    acetabular hemisphere (for a lateral cap ``ϑN + ϑ0 ≤ ϑCE``) and within π/2 of the
    pole. The peak is at the pole when the pole is loaded, on the cap border,
    ``p0 cos(ϑ0 − ∠(P, cap))``, when the pole lies in the cap, and on the rim,
    ``p0 cos(Θ_a − π/2)``, when the pole lies beyond it.

    Examples
    --------
    Hip A of Daniel 2004 (Tab. 5.5), ϑN = 4°, φN = 180°, ϑ0 = 28°:

    >>> from hipmodel.stress import frontal_force
    >>> R = frontal_force(2.78, np.radians(7.29))
    >>> res = necrosis_stress(R, np.radians(32), 0.0225, np.radians(4), np.pi, np.radians(28))
    >>> round(float(res.stress.p_max)), round(float(np.degrees(res.stress.pole_theta)), 1)
    (7815, 30.0)
    """
    _check(theta_ce, r, theta_n, phi_n, cap_radius)
    R = np.asarray(R, dtype=float)
    frame = acetabular_frame(theta_ce)
    c = cap_direction(theta_n, phi_n, theta_ce)
    if _angle(c, np.array([0.0, 0.0, 1.0])) + cap_radius > np.pi / 2 + _EPS:
        return _invalid(
            "cap_beyond_lateral_rim",
            "outside the necrosis model's validity: the necrotic cap reaches beyond the "
            "acetabular rim (for a lateral cap ϑN + ϑ0 > ϑCE)",
            strict,
        )
    try:  # the intact hip must be inside the model's validity first
        intact = contact_stress(R, theta_ce, r)
    except ModelDomainError as exc:
        return _invalid(exc.reason, str(exc), strict)
    R_mag = float(np.linalg.norm(R))
    d = frame @ (-R / R_mag)
    P_a, why = cap_pole(d, c, cap_radius, frame @ intact.pole)
    if why == "cap_crosses_medial_border":
        return _crosses_border(strict)
    if P_a is None:
        return _invalid("no_solution", "no stress pole balances this load with the cap", strict)
    in_cap = _angle(c, P_a) < cap_radius
    M = cap_load(c, cap_radius)

    def load(P):
        return hemisphere_load(P) - M @ P

    def peak(p0, theta_a):
        return cap_peak(P_a, c, cap_radius, p0)

    s = _finish(R_mag, r, P_a, load(P_a), frame, c, cap_radius, peak)
    return NecrosisResult(s, True, pole_in_cap=in_cap)


def necrosis_stress_numerical(
    R: ArrayLike,
    theta_ce: float,
    r: float,
    theta_n: float,
    phi_n: float,
    cap_radius: float,
    *,
    n_theta: int = 720,
    n_phi: int = 1440,
) -> StressResult:
    """Independent check of :func:`necrosis_stress` by direct quadrature (§4, §9).

    The load ``∫ max(0, n·P) n dΩ`` over the acetabular hemisphere minus the cap is
    summed on a midpoint grid aligned with the acetabular axis (so the rim is a grid
    line), the pole is found by the same direction equations, and the peak is taken as
    the largest stress on the grid, on the rim and on the cap border sampled finely —
    not from the peak rule of the closed form. With ``cap_radius = 0`` it checks the
    intact model.

    Parameters
    ----------
    R, theta_ce, r, theta_n, phi_n, cap_radius
        As for :func:`necrosis_stress` (units [N or W_B], [rad], [m]).
    n_theta, n_phi : int, optional
        Grid cells in polar angle (0…π/2) and azimuth.

    Returns
    -------
    StressResult
    """
    R = np.asarray(R, dtype=float)
    frame = acetabular_frame(theta_ce)
    c = cap_direction(theta_n, phi_n, theta_ce)
    R_mag = float(np.linalg.norm(R))
    d = frame @ (-R / R_mag)
    start = frame @ contact_stress(R, theta_ce, r).pole
    P_a, load, pts = _quadrature_pole(d, c, cap_radius, start, n_theta, n_phi, tol=1e-12)
    if P_a is None:
        raise ModelDomainError("no_solution", "quadrature found no stress pole")
    cosmax = quadrature_peak(P_a, c, cap_radius, pts)
    return _finish(R_mag, r, P_a, load(P_a), frame, c, cap_radius, lambda p0, _: p0 * cosmax)
