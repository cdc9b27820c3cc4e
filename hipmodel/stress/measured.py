"""Contact stress of a force measured in the pelvic frame (docs/activity.md).

The forces measured in vivo (Bergmann 2001) are given in a pelvic frame;
:func:`pelvic_to_acetabular` takes them to the acetabular frame of §3.1 and
:func:`measured_force_stress` gives the stress they cause.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.stress.acetabular import AcetabularStress, acetabular_stress
from hipmodel.stress.validity import _validity

__all__ = ["pelvic_to_acetabular", "measured_force_stress"]

FloatArray = NDArray[np.float64]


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

