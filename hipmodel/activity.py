"""Contact stress over an activity from a measured hip force (docs/activity.md).

A time series of the hip joint force measured by an instrumented prosthesis, in the
pelvic frame of Bergmann 2001 (x medial, y anterior, z superior) in % body weight, is
taken to the acetabular frame of a normal (β 49.4°) and a dysplastic (β 10°) hip, γ 70.3°
(:func:`hipmodel.stress.pelvic_to_acetabular`), and the cosine model of §3.1 gives per
sample R/W_B, ϑ_Ra, the pole Θ_a and p_max/W_B. A sample outside the model's validity is
marked with the reason and carries NaN; the others are computed as usual.

References
----------
.. [1] Bergmann G et al. (2001). Hip contact forces and gait patterns from routine
   activities. J Biomech 34:859-871. doi:10.1016/S0021-9290(01)00040-9
.. [2] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, §5.4 (activities, physiognomic cup).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.stress import (
    MIN_FUNCTIONAL_ANGLE,
    measured_force_stress,
    pelvic_to_acetabular,
)

__all__ = [
    "NORMAL_BETA", "DYSPLASTIC_BETA", "GAMMA", "DEFAULT_RADIUS",
    "OrientationSeries", "ActivityResult", "orientation_stress", "activity_stress",
    "synthetic_walking",
]

FloatArray = NDArray[np.float64]

#: Orientation of a normal acetabulum, rotation about x [rad] (§3.4).
NORMAL_BETA = float(np.radians(49.4))
#: Orientation modelling a dysplastic acetabulum [rad] (§3.4).
DYSPLASTIC_BETA = float(np.radians(10.0))
#: Second rotation, about z, both orientations [rad] (§3.4).
GAMMA = float(np.radians(70.3))
#: Default radius of the articular sphere [m] (§8).
DEFAULT_RADIUS = 0.027


@dataclass(frozen=True)
class OrientationSeries:
    """Stress over the samples for one orientation of the acetabulum.

    Attributes
    ----------
    theta_ra : ndarray
        Angle of the load from the acetabular axis ϑ_Ra [rad].
    phi_ra : ndarray
        Azimuth of the load (and of the pole) about the axis [rad].
    pole_theta : ndarray
        Polar angle of the stress pole from the axis Θ_a [rad].
    p0, p_max : ndarray
        Stress at the pole and peak stress, per body weight [m⁻²].
    valid : ndarray of bool
    reason : ndarray of str
        ``""`` where valid, else ``"not_a_number"``, ``"zero_force"``,
        ``"force_outside_acetabulum"`` or ``"weight_bearing_area_too_small"``.
    """

    theta_ra: FloatArray
    phi_ra: FloatArray
    pole_theta: FloatArray
    p0: FloatArray
    p_max: FloatArray
    valid: NDArray[np.bool_]
    reason: NDArray[np.str_]


@dataclass(frozen=True)
class ActivityResult:
    """Both orientations over an activity; ``R_bw`` = |F|/W_B per sample."""

    t: FloatArray
    R_bw: FloatArray
    normal: OrientationSeries
    dysplastic: OrientationSeries


def orientation_stress(F_bw: ArrayLike, beta: float, gamma: float,
                       r: float) -> OrientationSeries:
    """Cosine-model stress of measured forces for one acetabular orientation (§3.4).

    Parameters
    ----------
    F_bw : array_like, shape (n, 3)
        Force on the femoral head, pelvic frame, per body weight [1].
    beta, gamma : float
        Rotations about x and z [rad].
    r : float
        Radius of the articular sphere [m].

    Returns
    -------
    OrientationSeries
        The numbers of :func:`hipmodel.stress.measured_force_stress` sample by
        sample (the same call), with the reason of every invalid sample.
    """
    F = np.atleast_2d(np.asarray(F_bw, dtype=float))
    finite = np.isfinite(F).all(axis=-1)
    F0 = np.where(finite[:, None], F, 0.0)
    load = pelvic_to_acetabular(-F0, beta, gamma)
    mag = np.linalg.norm(load, axis=-1)
    transverse = np.hypot(load[:, 0], load[:, 1])
    eps = np.arctan2(load[:, 2], transverse)
    theta_ra = np.arctan2(transverse, load[:, 2])
    phi_ra = np.arctan2(load[:, 1], load[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        acs = measured_force_stress(F0, beta, gamma, r)
    reason = np.full(len(F), "", dtype=object)
    reason[~finite] = "not_a_number"
    reason[finite & (mag == 0)] = "zero_force"
    reason[(reason == "") & (eps <= 0)] = "force_outside_acetabulum"
    small = (reason == "") & ~(acs.functional_angle >= MIN_FUNCTIONAL_ANGLE)
    reason[small] = "weight_bearing_area_too_small"
    valid = reason == ""
    nan = np.nan
    return OrientationSeries(
        theta_ra=np.where(finite & (mag > 0), theta_ra, nan),
        phi_ra=np.where(finite & (mag > 0), phi_ra, nan),
        pole_theta=np.where(valid, acs.theta_a, nan),
        p0=np.where(valid, acs.p0, nan),
        p_max=np.where(valid, acs.p_max, nan),
        valid=valid,
        reason=reason.astype(str),
    )


def activity_stress(t: ArrayLike, F_pbw: ArrayLike, *, beta_normal: float = NORMAL_BETA,
                    beta_dysplastic: float = DYSPLASTIC_BETA, gamma: float = GAMMA,
                    r: float = DEFAULT_RADIUS) -> ActivityResult:
    """R/W_B, ϑ_Ra, Θ_a and p_max/W_B over an activity, normal and dysplastic (§8).

    Parameters
    ----------
    t : array_like, shape (n,)
        Time [s] or % of the cycle, only carried along.
    F_pbw : array_like, shape (n, 3)
        Measured force on the femoral head, pelvic frame (x medial, y anterior,
        z superior) [% body weight].
    beta_normal, beta_dysplastic, gamma : float, optional
        Orientations [rad].
    r : float, optional
        Radius of the articular sphere [m], 27 mm by default.
    """
    F = np.atleast_2d(np.asarray(F_pbw, dtype=float)) / 100.0
    t = np.asarray(t, dtype=float).reshape(-1)
    if F.shape != (len(t), 3):
        raise ValueError(f"need one force (3 components) per sample, got {F.shape} for "
                         f"{len(t)} samples")
    with np.errstate(invalid="ignore"):
        R = np.linalg.norm(F, axis=-1)
    return ActivityResult(t, R, orientation_stress(F, beta_normal, gamma, r),
                          orientation_stress(F, beta_dysplastic, gamma, r))


def synthetic_walking(n: int = 101) -> tuple[FloatArray, FloatArray]:
    """A synthetic walking cycle made by this code (not measured) [% cycle, % BW].

    Magnitude: two stance peaks, 240 % BW at 15 % and 220 % BW at 48 % of the cycle, on a
    swing plateau of 20 % BW, smooth Gaussian bumps; direction: down, 12° laterally
    and 5°–(−5°) antero-posteriorly across stance (a plausible, not a published, shape).
    """
    t = np.linspace(0.0, 100.0, n)
    mag = (20 + 220 * np.exp(-0.5 * ((t - 15) / 7) ** 2)
           + 200 * np.exp(-0.5 * ((t - 48) / 8) ** 2)
           + 60 * np.exp(-0.5 * ((t - 32) / 10) ** 2))
    lat = np.radians(12.0)
    ap = np.radians(5.0 - 10.0 * np.clip(t / 60.0, 0, 1))
    u = np.stack([-np.sin(lat) * np.ones_like(t), np.sin(ap),
                  -np.cos(lat) * np.cos(ap)], -1)
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    return t, mag[:, None] * u
