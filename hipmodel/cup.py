"""Physiognomic acetabular cup: a cup with a fixed non-weight-bearing hole (§8, §4).

A cup whose medial part does not bear load — here a circular hole of angular radius
ϑ0 — is evaluated with the cap model of the necrosis (docs/models.md §4), the cap fixed to
the acetabulum instead of the femoral head. For one static load both are an unloaded
spherical cap on the contact sphere; what differs is the frame in which it is placed:
the hole is given in the acetabular frame of the measured-force model (§3.4), relative
to the cup's pole (its axis of symmetry) and its medial meridian, so over an activity
it stays fixed in the pelvis while R moves.

Frame of the hole (the acetabular frame of :func:`hipmodel.stress.pelvic_to_acetabular`):
polar angle ϑH from the cup's pole, azimuth φH about the pole measured from the
**medial meridian** (the half-plane through the pole and the pelvic medial direction
x_p), increasing right-handedly about the pole; for the published orientations
(β 49.4° or 10°, γ 70.3°) φH = 90° is the meridian on the superior side and 180° is
lateral. The pole of the stress is reported in the same angles (Θ_a, Φ_a).

The closed form holds while the whole hole lies in the loaded area: on the acetabular
hemisphere (``ϑH + ϑ0 ≤ 90°``, else the cup is refused, ``hole_beyond_rim``) and within
π/2 of the stress pole (else the sample is refused, ``hole_crosses_loaded_border``).

References
----------
.. [1] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, §4.4 (necrosis: the cap integral), §5.4 (physiognomic cup).
.. [2] Bergmann G et al. (2001). Hip contact forces and gait patterns from routine
   activities. J Biomech 34:859-871 (pelvic frame of measured forces).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.activity import DEFAULT_RADIUS, GAMMA, NORMAL_BETA, orientation_stress
from hipmodel.geometry import unit_from_angles
from hipmodel.necrosis import cap_load, cap_peak, cap_pole
from hipmodel.stress import hemisphere_load, pelvic_to_acetabular
from hipmodel.validation import ModelDomainError, check_range

__all__ = [
    "CupHole", "CupSeries", "CupResult", "DEFAULT_HOLE", "REASONS",
    "medial_azimuth", "hole_centre", "check_hole", "cup_stress", "cup_stress_single",
]

FloatArray = NDArray[np.float64]
_EPS = 1e-9

#: Why a sample (or the whole cup) is not evaluated: code → explanation.
REASONS: dict[str, str] = {
    "not_a_number": "a force component is not a number",
    "zero_force": "the force is zero: there is no stress to compute",
    "force_outside_acetabulum": (
        "outside the contact-stress model's validity: the force points at or beyond the "
        "rim of the cup, so the hemisphere cannot carry it"),
    "weight_bearing_area_too_small": (
        "outside the contact-stress model's validity: the weight-bearing area of the intact "
        "cup is below a functional angle of 10° (the cosine model treats the cartilage as a "
        "thin layer, which a band this narrow is not)"),
    "hole_beyond_rim": (
        "outside the cap model's validity: the hole reaches beyond the rim of the cup "
        "(ϑH + ϑ0 > 90°); the closed form needs the whole hole on the acetabular "
        "hemisphere"),
    "hole_crosses_loaded_border": (
        "outside the cap model's validity: the hole crosses the border of the loaded area "
        "(part of it lies more than 90° from the stress pole, where the cup carries no "
        "load, part less); the closed form of §4 needs the whole hole inside the loaded "
        "area or wholly outside it"),
    "no_solution": "no stress pole balances this load with the hole",
    "medial_direction_along_axis": (
        "the pelvic medial direction lies along the cup's axis for this orientation (γ "
        "near 0° or ±180°), so the hole's azimuth from the medial meridian is undefined"),
}


@dataclass(frozen=True)
class CupHole:
    """The non-weight-bearing hole of the cup, fixed to the acetabulum.

    Attributes
    ----------
    size : float
        Angular radius ϑ0 [rad].
    theta : float
        Angle of its centre from the cup's pole ϑH [rad].
    phi : float
        Azimuth of its centre about the pole from the medial meridian φH [rad]
        (0 medial, π/2 the superior side for the published orientations).
    """

    size: float
    theta: float
    phi: float


#: A medial hole the size of an acetabular fossa: ϑ0 = 20°, centre 40° from the pole on the
#: medial meridian. Over the synthetic walking cycle it stays inside the loaded area in the
#: normal orientation (p_max up by 1.6–5 %) and wholly outside it in the dysplastic one
#: (no change) — docs/cup.md.
DEFAULT_HOLE = CupHole(size=float(np.radians(20.0)), theta=float(np.radians(40.0)), phi=0.0)


@dataclass(frozen=True)
class CupSeries:
    """Stress of one cup (intact or with the hole) per sample.

    Attributes
    ----------
    theta_a : ndarray
        Polar angle of the stress pole from the cup's pole Θ_a [rad].
    phi_a : ndarray
        Azimuth of the stress pole from the medial meridian Φ_a [rad], in [0, 2π).
    p0 : ndarray
        Stress at the pole [m⁻² for forces per body weight].
    p_max : ndarray
        Peak stress [m⁻²].
    pole_in_hole : ndarray of bool
        Whether the stress pole lies in the hole (the peak is then on its border).
    valid : ndarray of bool
    reason : ndarray of str
        ``""`` where valid, else a key of :data:`REASONS`.
    hole_unloaded : ndarray of bool
        The whole hole lies more than 90° from the stress pole, where the intact cup
        carries nothing: the cup with the hole then has exactly the intact stress.
    """

    theta_a: FloatArray
    phi_a: FloatArray
    p0: FloatArray
    p_max: FloatArray
    pole_in_hole: NDArray[np.bool_]
    valid: NDArray[np.bool_]
    reason: NDArray[np.str_]
    hole_unloaded: NDArray[np.bool_]


@dataclass(frozen=True)
class CupResult:
    """Intact cup and cup with the hole for the same forces.

    Attributes
    ----------
    R_bw : ndarray
        |F|/W_B per sample [1].
    theta_ra, phi_ra : ndarray
        Angle of the load from the cup's pole ϑ_Ra and its azimuth from the medial
        meridian φ_Ra [rad] (NaN for a zero or non-finite force).
    intact, hole : CupSeries
    pmax_ratio : ndarray
        p_max with the hole / p_max intact [1] (NaN unless both are valid).
    pole_shift : ndarray
        Angle between the two stress poles [rad] (NaN unless both are valid).
    hole_margin : ndarray
        Angular distance between the hole and the border of the loaded area (the circle
        π/2 from the pole of the cup with the hole) [rad]: ``π/2 − ∠(P, c) − ϑ0`` for a
        hole inside the loaded area, ``∠(P, c) − ϑ0 − π/2`` for a hole wholly outside
        it; ≥ 0 where valid (a hole across the border is refused), NaN elsewhere.
    hole_centre : ndarray, shape (3,)
        Unit centre of the hole, acetabular frame (axis = third component).
    medial_azimuth : float
        Azimuth of the medial meridian in the acetabular frame [rad].
    """

    R_bw: FloatArray
    theta_ra: FloatArray
    phi_ra: FloatArray
    intact: CupSeries
    hole: CupSeries
    pmax_ratio: FloatArray
    pole_shift: FloatArray
    hole_margin: FloatArray
    hole_centre: FloatArray
    medial_azimuth: float


def _wrap(a):
    """Azimuth in [0, 2π) [rad], as the hole's φH is given."""
    return np.mod(np.asarray(a, dtype=float), 2 * np.pi)


def medial_azimuth(beta: float, gamma: float) -> float:
    """Azimuth of the medial meridian in the acetabular frame of (β, γ) [rad].

    The pelvic medial direction x_p taken to the acetabular frame
    (:func:`~hipmodel.stress.pelvic_to_acetabular`, §3.4) and projected onto the plane of
    the rim; with the reading of that function it is ``atan2(0, sin γ)``, i.e. 0 for
    0 < γ < π, whatever β.

    Raises
    ------
    ModelDomainError
        ``medial_direction_along_axis`` when x_p lies within 1° of the axis.
    """
    m = pelvic_to_acetabular(np.array([1.0, 0.0, 0.0]), beta, gamma)
    transverse = float(np.hypot(m[0], m[1]))
    if transverse < np.sin(np.radians(1.0)):
        raise ModelDomainError("medial_direction_along_axis",
                               REASONS["medial_direction_along_axis"])
    return float(np.arctan2(m[1], m[0]))


def check_hole(hole: CupHole) -> None:
    """Range checks of the hole and the rim condition ``ϑH + ϑ0 ≤ 90°``.

    Raises
    ------
    hipmodel.validation.InputRangeError
        A value out of its range (``hole_size_deg``, ``hole_theta_deg``,
        ``hole_phi_deg``).
    ModelDomainError
        ``hole_beyond_rim``.
    """
    check_range("hole_size_deg", hole.size)
    check_range("hole_theta_deg", hole.theta)
    check_range("hole_phi_deg", hole.phi)
    if hole.theta + hole.size > np.pi / 2 + _EPS:
        total = np.degrees(hole.theta + hole.size)
        raise ModelDomainError("hole_beyond_rim",
                               f"{REASONS['hole_beyond_rim']}: ϑH + ϑ0 = {total:.4g}°")


def hole_centre(hole: CupHole, beta: float, gamma: float) -> FloatArray:
    """Unit centre of the hole in the acetabular frame of (β, γ) (axis = z)."""
    return unit_from_angles(hole.theta, hole.phi + medial_azimuth(beta, gamma))


def _empty(n: int) -> dict[str, np.ndarray]:
    nan = np.full(n, np.nan)
    return {"theta_a": nan.copy(), "phi_a": nan.copy(), "p0": nan.copy(),
            "p_max": nan.copy(), "pole_in_hole": np.zeros(n, bool)}


def cup_stress(
    F_bw: ArrayLike,
    hole: CupHole = DEFAULT_HOLE,
    *,
    beta: float = NORMAL_BETA,
    gamma: float = GAMMA,
    r: float = DEFAULT_RADIUS,
) -> CupResult:
    """Intact cup and cup with a hole for forces measured in the pelvic frame (§8, §4).

    Parameters
    ----------
    F_bw : array_like, shape (n, 3) or (3,)
        Force on the femoral head, pelvic frame of Bergmann 2001 (x medial, y anterior,
        z superior), per body weight [1] (a row of NaN marks a missing sample).
    hole : CupHole, optional
        The hole, fixed to the acetabulum: ϑ0, ϑH, φH [rad]; :data:`DEFAULT_HOLE`.
    beta, gamma : float, optional
        Orientation of the acetabulum, rotations about x and z [rad] (§3.4), by default
        the normal one (β 49.4°, γ 70.3°).
    r : float, optional
        Radius of the articular sphere [m], 27 mm by default.

    Returns
    -------
    CupResult
        Per sample: intact (§3.1, the numbers of :func:`hipmodel.activity.
        orientation_stress`) and with the hole (§4: ``R = p0 r² [H(P) − M P]``,
        H the hemisphere load, M the cap matrix :func:`~hipmodel.necrosis.cap_load`);
        samples outside either model's validity carry NaN and the reason.

    Raises
    ------
    hipmodel.validation.InputRangeError
        Hole, r, β or γ out of range.
    ModelDomainError
        The hole reaches beyond the rim (``hole_beyond_rim``) or the medial meridian is
        undefined: a property of the cup, so no sample is computed.

    Notes
    -----
    Each sample with the hole is solved by the safeguarded Newton iteration of the
    necrosis model (:func:`~hipmodel.necrosis.cap_pole`), started from the previous
    sample's pole when that one was solved (a continuation along the activity), else
    from the intact pole; the unique true pole (the load is the gradient of a convex
    energy) does not depend on the start. The peak follows the rules of §4: at the pole,
    on the hole's border ``p0 cos(ϑ0 − ∠(P, hole))`` when the pole is in the hole, or
    on the rim ``p0 cos(Θ_a − π/2)``.
    """
    check_hole(hole)
    check_range("r_mm", r)
    check_range("beta_deg", beta)
    check_range("gamma_deg", gamma)
    c = hole_centre(hole, beta, gamma)
    phi_m = medial_azimuth(beta, gamma)
    F = np.atleast_2d(np.asarray(F_bw, dtype=float))
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"need forces of 3 components, got shape {F.shape}")
    n = len(F)
    intact_o = orientation_stress(F, beta, gamma, r)
    finite = np.isfinite(F).all(axis=-1)
    load = pelvic_to_acetabular(-np.where(finite[:, None], F, 0.0), beta, gamma)
    mag = np.linalg.norm(load, axis=-1)
    M = cap_load(c, hole.size)

    intact = _empty(n)
    intact["theta_a"] = intact_o.pole_theta
    intact["phi_a"] = np.where(intact_o.valid, _wrap(intact_o.phi_ra - phi_m), np.nan)
    intact["p0"], intact["p_max"] = intact_o.p0, intact_o.p_max
    ta, pa = intact_o.pole_theta, intact_o.phi_ra
    intact_pole = unit_from_angles(np.where(intact_o.valid, ta, 0.0),
                                   np.where(intact_o.valid, pa, 0.0))
    intact["pole_in_hole"] = intact_o.valid & (intact_pole @ c > np.cos(hole.size))

    out = _empty(n)
    reason = intact_o.reason.astype(object)
    margin = np.full(n, np.nan)
    prev: FloatArray | None = None
    unloaded = np.zeros(n, bool)
    for i in np.flatnonzero(intact_o.valid):
        gap = float(np.arccos(np.clip(intact_pole[i] @ c, -1.0, 1.0))) - hole.size
        if gap >= np.pi / 2:
            # The whole hole lies where the intact cup carries nothing (more than π/2
            # from its pole): the intact stress balances R with the hole too, and the
            # pole is unique, so it is the answer — exact, no closed form needed.
            unloaded[i] = True
            for k in ("theta_a", "phi_a", "p0", "p_max"):
                out[k][i] = intact[k][i]
            margin[i] = gap - np.pi / 2
            prev = None
            continue
        d = load[i] / mag[i]
        P, why = cap_pole(d, c, hole.size, intact_pole[i] if prev is None else prev)
        if P is None and prev is not None:  # a poor continuation start: the intact pole
            P, why = cap_pole(d, c, hole.size, intact_pole[i])
        if P is None:
            reason[i] = "hole_crosses_loaded_border" if why == "cap_crosses_medial_border" \
                else str(why)
            prev = None
            continue
        prev = P
        # p0 from the magnitude: |R| = p0 r² |H(P) − M P| (per body weight: m⁻²).
        p0 = mag[i] / (r * r * float(np.linalg.norm(hemisphere_load(P) - M @ P)))
        ang = float(np.arccos(np.clip(P @ c, -1.0, 1.0)))
        out["theta_a"][i] = float(np.arctan2(np.hypot(P[0], P[1]), P[2]))
        out["phi_a"][i] = float(_wrap(np.arctan2(P[1], P[0]) - phi_m))
        out["p0"][i] = p0
        out["p_max"][i] = cap_peak(P, c, hole.size, p0)
        out["pole_in_hole"][i] = ang < hole.size
        margin[i] = np.pi / 2 - ang - hole.size
    valid = reason == ""
    hole_s = CupSeries(**out, valid=valid, reason=reason.astype(str), hole_unloaded=unloaded)
    intact_s = CupSeries(**intact, valid=intact_o.valid, reason=intact_o.reason,
                         hole_unloaded=unloaded.copy())
    both = valid & intact_o.valid
    P_h = unit_from_angles(np.where(both, out["theta_a"], 0.0),
                           np.where(both, out["phi_a"], 0.0) + phi_m)
    shift = np.arccos(np.clip(np.einsum("ij,ij->i", P_h, intact_pole), -1.0, 1.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = out["p_max"] / intact["p_max"]
    return CupResult(
        R_bw=np.where(finite, np.linalg.norm(np.where(finite[:, None], F, 0.0), axis=-1),
                      np.nan),
        theta_ra=intact_o.theta_ra,
        phi_ra=np.where(np.isfinite(intact_o.phi_ra), _wrap(intact_o.phi_ra - phi_m), np.nan),
        intact=intact_s,
        hole=hole_s,
        pmax_ratio=np.where(both, ratio, np.nan),
        pole_shift=np.where(both, shift, np.nan),
        hole_margin=margin,
        hole_centre=c,
        medial_azimuth=phi_m,
    )


def cup_stress_single(
    F_bw: ArrayLike,
    hole: CupHole = DEFAULT_HOLE,
    *,
    beta: float = NORMAL_BETA,
    gamma: float = GAMMA,
    r: float = DEFAULT_RADIUS,
) -> CupResult:
    """:func:`cup_stress` for one force, refused as a whole outside the validity.

    Parameters
    ----------
    F_bw : array_like, shape (3,)
        Force on the femoral head, pelvic frame, per body weight [1].
    hole, beta, gamma, r
        As for :func:`cup_stress` ([rad], [m]).

    Returns
    -------
    CupResult
        With one sample, valid for both cups.

    Raises
    ------
    ModelDomainError
        When the intact cup or the cup with the hole is outside the model's validity;
        ``reason`` is a key of :data:`REASONS`.

    Examples
    --------
    A walking-like force (240 % BW, down and 12° lateral) on the default medial hole:

    >>> F = 2.4 * np.array([-np.sin(np.radians(12)), 0.0, -np.cos(np.radians(12))])
    >>> res = cup_stress_single(F)
    >>> round(float(res.intact.p_max[0])), round(float(res.hole.p_max[0]))
    (1782, 1845)
    """
    F = np.asarray(F_bw, dtype=float)
    if F.shape != (3,):
        raise ValueError(f"need one force of 3 components, got shape {F.shape}")
    res = cup_stress(F[None, :], hole, beta=beta, gamma=gamma, r=r)
    for s in (res.intact, res.hole):
        if not s.valid[0]:
            code = str(s.reason[0])
            raise ModelDomainError(code, REASONS.get(code, code))
    return res
