"""Cosine contact stress in the acetabular frame (docs/models.md §3).

:func:`acetabular_stress` gives the pole, p0, the peak, the functional angle and the
gradient index for a load of any direction given by its angle ϑ_Ra from the acetabular
axis and its azimuth; no limit on the weight-bearing area is applied here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.stress.pole import _EPS_SWITCH, _complement, _pole, _ratios

__all__ = ["AcetabularStress", "acetabular_stress"]

FloatArray = NDArray[np.float64]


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
