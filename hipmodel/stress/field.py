"""The cosine stress field itself and its resultant over the hemisphere (§3.1, §3.3).

:func:`stress_field` is ``p0 max(0, u·P)`` at points of the articular sphere (with an
optional unloaded cap); :func:`hemisphere_load` is the closed form of its integral over
the acetabular hemisphere, the vector form of the pole equation.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.stress.pole import _d_of_u

__all__ = ["hemisphere_load", "stress_field"]

FloatArray = NDArray[np.float64]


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
