"""Hip joint resultant force in one-legged stance: the reduction model (HIPSTRESS).

Nine effective muscles in three groups (anterior α, middle β, posterior γ) share one
tension per group; the 6×6 static equilibrium of the pelvis and upper body gives the
resultant force R and the three tensions (docs/models.md §2). The moment equations do
not contain R, so they are solved first as a batched 3×3 system and R follows from the
force balance.

References
----------
.. [1] Iglič A, Srakar F, Antolič V (1993). Influence of the pelvic shape on the
   biomechanical status of the hip. Clin Biomech 8:223-224.
   doi:10.1016/0268-0033(93)90019-E
.. [2] Iglič A, Antolič V, Srakar F (1993). Biomechanical analysis of various
   operative hip joint rotation center shifts. Arch Orthop Trauma Surg 112:124-126.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.muscles import FEMUR_LENGTH_M, MUSCLE_SETS, REFERENCE_PELVIS_M
from hipmodel.validation import ModelDomainError, check_range

__all__ = ["ForceResult", "resultant_force", "LEG_WEIGHT_FRACTION", "GROUPS"]

FloatArray = NDArray[np.float64]

#: Weight of the loaded leg W_L as a fraction of body weight (§2, step 3).
LEG_WEIGHT_FRACTION = 0.16
#: Muscle groups of the reduction model, in the order of the tension vector.
GROUPS = ("a", "b", "g")

_NINE = MUSCLE_SETS["9"]
_GROUP_OF = np.array([GROUPS.index(g) for g in _NINE.groups or ()])
# Femoral points that lie on the greater trochanter (all but the two knee insertions).
_TROCHANTERIC = np.abs(_NINE.femoral[:, 0]) < 0.10


@dataclass(frozen=True)
class ForceResult:
    """Result of the reduction model, normalised to body weight W_B.

    Attributes
    ----------
    R : ndarray, shape (..., 3)
        Hip joint resultant force R/W_B in the model frame (x down, y posterior,
        z medial) [1].
    magnitude : ndarray
        |R|/W_B [1].
    theta_R : ndarray
        Inclination of R from the vertical in the frontal plane,
        ``atan2(−R_z, R_x)``, positive laterally [rad].
    tensions : ndarray, shape (..., 3)
        Group tensions σ_α, σ_β, σ_γ divided by W_B [m⁻²].
    muscle_forces : ndarray, shape (..., 9)
        Magnitudes of the nine muscle forces divided by W_B [1].
    valid : ndarray of bool
        False where the case is outside the model (a negative group tension or a
        singular system); the numbers there are NaN.
    """

    R: FloatArray
    magnitude: FloatArray
    theta_R: FloatArray
    tensions: FloatArray
    muscle_forces: FloatArray
    valid: NDArray[np.bool_]


def _geometry(l, C, H, z, x):
    """Patient-scaled attachment points (§2 steps 1-2) of N hips, muscle-major.

    Returns pelvic and femoral points as tuples of three arrays (x, y, z) broadcastable
    to (9, N) [m]; the y coordinates are not scaled and stay (9, 1).
    """
    ref = REFERENCE_PELVIS_M
    P, F = _NINE.pelvic, _NINE.femoral
    t = _TROCHANTERIC[:, None]
    fx = np.where(t, F[:, 0:1] * (x / ref["x"]), F[:, 0:1])
    fz = np.where(t, F[:, 2:3] * (z / ref["z"]), F[:, 2:3])
    # Leg abducted so that the foot lies under the centre of gravity: rotate by −ϑ,
    # ϑ = arcsin(b / x0), b = 0.24 l.
    s = 0.24 * l / FEMUR_LENGTH_M
    c = np.sqrt(1.0 - s * s)
    pelvic = (P[:, 0:1] * (H / ref["H"]), P[:, 1:2], P[:, 2:3] * (C / ref["C"]))
    return pelvic, (fx * c - fz * s, F[:, 1:2], fx * s + fz * c)


# Muscle indices of each group.
_GROUP_INDEX = [np.flatnonzero(_GROUP_OF == g).tolist() for g in range(3)]


def _cofactors(row0, row1, row2):
    """Cramer's rule for G σ = (0, rhs_y, 0), G[row = moment component, column = group]:
    σ_g = rhs_y · cofactor(1, g) / det G. Returns the three cofactors and det G; plain
    arithmetic, so floats (one hip) and arrays give the same bits."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = row0, row1, row2
    c10 = a02 * a21 - a01 * a22
    c11 = a00 * a22 - a02 * a20
    c12 = a01 * a20 - a00 * a21
    return c10, c11, c12, a10 * c10 + a11 * c11 + a12 * c12


def _solve_flat(l, C, H, z, x):
    (px, py, pz), (fx, fy, fz) = _geometry(l, C, H, z, x)
    dx, dy, dz = fx - px, fy - py, fz - pz  # dy is (9, 1): y is never scaled
    k = _NINE.pcsa[:, None] / np.sqrt(dx * dx + dy * dy + dz * dz)
    ax, ay, az = dx * k, dy * k, dz * k  # A_i e_i: force per unit tension [m²]
    # Force and moment (r_i × A_i e_i) per unit tension, summed per group in one matmul:
    # (6 components, 3 groups, N).
    parts = np.stack([ax, ay, az, py * az - pz * ay, pz * ax - px * az, px * ay - py * ax])
    # Sums in a fixed order (not BLAS), so one hip gives the same bits alone or in a batch.
    g = np.stack([sum(parts[:, i] for i in idx[1:]) + parts[:, idx[0]]
                  for idx in _GROUP_INDEX], axis=1)
    # Body weight less the loaded leg acts at z = a (§2 step 3), W_B = 1; the moment
    # equation G σ = −(a × W) has only a y component, −a w.
    w = 1.0 - LEG_WEIGHT_FRACTION
    rhs_y = -(0.5 * l - LEG_WEIGHT_FRACTION * 0.24 * l)
    c10, c11, c12, det = _cofactors(g[3], g[4], g[5])
    ok = np.abs(det) > 1e-18
    inv = rhs_y / np.where(ok, det, 1.0)
    sigma = np.stack([c10 * inv, c11 * inv, c12 * inv])  # (3 groups, N)
    R = (g[:3, 0] * sigma[0] + g[:3, 1] * sigma[1] + g[:3, 2] * sigma[2]).T.copy()
    R[:, 0] += w
    forces = (sigma[_GROUP_OF] * _NINE.pcsa[:, None]).T
    valid = ok & (sigma >= 0.0).all(axis=0)
    return R, sigma.T, forces, valid


def resultant_force(
    l: ArrayLike,
    C: ArrayLike,
    H: ArrayLike,
    z: ArrayLike,
    x: ArrayLike,
    *,
    strict: bool = True,
    chunk: int = 65536,
) -> ForceResult:
    """Hip joint resultant force in one-legged stance, reduction model.

    Parameters
    ----------
    l : array_like
        Interhip distance, between the femoral head centres [m].
    C : array_like
        Pelvic width: horizontal distance from the head centre to the most lateral
        point of the iliac wing [m].
    H : array_like
        Pelvic height: vertical distance from the head centre to the top of the iliac
        crest [m].
    z : array_like
        Horizontal (lateral) coordinate of the effective muscle attachment point on
        the greater trochanter, positive lateral [m].
    x : array_like
        Vertical coordinate of that point, positive below the head centre [m].
    strict : bool, optional
        If true (default), raise :class:`~hipmodel.validation.ModelDomainError` when
        any hip is outside the model; if false, return NaN there and flag it in
        ``valid``.
    chunk : int, optional
        Number of hips solved per block (keeps the temporaries in cache).

    Returns
    -------
    ForceResult

    Raises
    ------
    InputRangeError
        If an input lies outside its physiological range.
    ModelDomainError
        With ``strict``, if a group tension comes out negative (the geometry cannot be
        balanced by pulling muscles).

    Notes
    -----
    Solves ``Σ F_i − R + W = 0`` and ``Σ r_i × F_i + a × W = 0`` with
    ``F_i = σ_g(i) A_i e_i`` (Iglič et al. 1993, Eqs. 1-2; docs/models.md §2).
    The reference pelvis gives R/W_B = 2.348 and ϑR = 9.13°.

    Examples
    --------
    >>> res = resultant_force(0.169, 0.0585, 0.1352, 0.071, 0.0265)
    >>> round(float(res.magnitude), 3), round(float(np.degrees(res.theta_R)), 2)
    (2.348, 9.13)
    """
    arrays = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (l, C, H, z, x)))
    for name, v in zip(("l_mm", "c_mm", "h_mm", "z_mm", "x_mm"), arrays, strict=True):
        check_range(name, v)
    shape = arrays[0].shape
    flat = [a.ravel() for a in arrays]
    n = flat[0].size
    if n <= chunk:  # one block: no copies
        R, sigma, forces, valid = _solve_flat(*flat)
    else:
        R = np.empty((n, 3))
        sigma = np.empty((n, 3))
        forces = np.empty((n, 9))
        valid = np.empty(n, dtype=bool)
        for s in range(0, n, chunk):
            sl = slice(s, s + chunk)
            R[sl], sigma[sl], forces[sl], valid[sl] = _solve_flat(*(f[sl] for f in flat))
    if strict and not valid.all():
        i = int(np.flatnonzero(~valid)[0])
        raise ModelDomainError(
            "negative_group_tension",
            "outside the reduction model's validity: the muscle groups cannot balance "
            "this pelvis in one-legged stance (a group tension would be negative, "
            f"σ/W_B = {np.array2string(sigma[i], precision=1)} m⁻²)"
            + (f" for hip {i}" if n > 1 else ""),
        )
    if not valid.all():
        R[~valid] = np.nan
        sigma[~valid] = np.nan
        forces[~valid] = np.nan
    mag = np.sqrt(R[:, 0] ** 2 + R[:, 1] ** 2 + R[:, 2] ** 2)
    theta = np.arctan2(-R[:, 2], R[:, 0])
    return ForceResult(
        R=R.reshape(shape + (3,)),
        magnitude=mag.reshape(shape),
        theta_R=theta.reshape(shape),
        tensions=sigma.reshape(shape + (3,)),
        muscle_forces=forces.reshape(shape + (9,)),
        valid=valid.reshape(shape),
    )
