"""Contact stress of a resultant force in the model frame (docs/models.md §3).

:func:`contact_stress` takes a force of any direction through the acetabular frame of
:func:`hipmodel.geometry.acetabular_frame`; :func:`contact_stress_frontal` is the same
solution written in the frontal plane (the HIPSTRESS method of §3.2), for populations of
hips without 3-D frames. Both return a :class:`StressResult` and apply the validity
limits of :mod:`hipmodel.stress.validity`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.geometry import acetabular_frame, model_to_anatomical
from hipmodel.stress.acetabular import acetabular_stress
from hipmodel.stress.pole import _frontal_complement
from hipmodel.stress.validity import MIN_FUNCTIONAL_ANGLE, _raise_first, _validity
from hipmodel.validation import check_range

__all__ = [
    "StressResult",
    "contact_stress",
    "contact_stress_frontal",
    "frontal_force",
    "pole_angles",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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
