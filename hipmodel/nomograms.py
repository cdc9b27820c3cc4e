"""Nomograms of the hip joint force and the peak contact stress (docs/nomograms.md).

Charts that let a clinician estimate p_max without a computer, all drawn from the
reduction model (§2) and the cosine contact-stress model (§3.2):

* J.1 — R/W_B against l/2, one curve per z (C, H of the reference pelvis);
* J.2–J.6 — ϑR against l/2, one chart per C, one panel per H, one curve per z;
* J.7–J.9 — p_max r²/W_B against ϑR + ϑCE, one curve per R/W_B.

The vertical trochanter coordinate x is not on any chart: every curve is drawn at
:data:`CHART_X`. :func:`read_nomograms` reads the charts by one of two rules: ``"nearest"``,
the rule of the dissertation (§5.2.3.1 of Daniel 2004: the nearest chart (C), panel (H)
and curve (z, R/W_B), read at the abscissa), or ``"interpolated"``, ours: the value of
each drawn curve at the abscissa, then linear interpolation between the two neighbouring
curves, panels and charts.
Everything is SI inside (m, rad, N, Pa).

References
----------
.. [1] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, §5.2.3.1 (use of the nomograms), Fig. 5.19 (reading error), App. J.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hipmodel.force import resultant_force
from hipmodel.muscles import REFERENCE_PELVIS_M
from hipmodel.stress import contact_stress_frontal

__all__ = [
    "CHART_X", "HALF_L", "J1_Z", "J2_C", "J2_H", "J2_Z", "J7_RANGES_DEG", "J7_R_BW",
    "RULES", "Reading", "j1_values", "j2_values", "j7_values", "read_nomograms",
    "synthetic_cohort", "reading_errors",
]

FloatArray = NDArray[np.float64]

#: Vertical trochanter coordinate x at which every chart is drawn [m]. The worked
#: example of §7 does not state x; 5 mm is where our direct computation of that example
#: gives the published program value (3.2 MPa). x ± 10 mm changes p_max by about ±3 %.
CHART_X = 0.005
#: Abscissa of J.1–J.6: half the interhip distance, 5–11 cm [m].
HALF_L = np.linspace(0.05, 0.11, 61)
#: Curves of J.1 and J.2–J.6: trochanter coordinate z [m].
J1_Z = (0.04, 0.05, 0.06, 0.07, 0.08)
J2_Z = J1_Z
#: One chart J.2…J.6 per pelvic width C [m].
J2_C = (0.03, 0.04, 0.05, 0.06, 0.07)
#: One panel per pelvic height H [m].
J2_H = (0.12, 0.135, 0.15)
#: Abscissa ranges of J.7, J.8, J.9: ϑR + ϑCE [deg].
J7_RANGES_DEG = ((15.0, 20.0), (20.0, 30.0), (30.0, 60.0))
#: Curves of J.7–J.9: R/W_B.
J7_R_BW = (1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5, 5.0)
#: Reading rules: the dissertation's nearest chart/panel/curve (§5.2.3.1), and linear
#: interpolation between them.
RULES = ("nearest", "interpolated")


def j1_values(half_l: ArrayLike, z: ArrayLike, x: float = CHART_X) -> FloatArray:
    """R/W_B of chart J.1 (C and H of the reference pelvis, §2).

    Parameters
    ----------
    half_l, z : array_like
        Half the interhip distance l/2 and trochanter coordinate z [m], broadcast.
    x : float, optional
        Vertical trochanter coordinate [m].

    Returns
    -------
    ndarray
        |R|/W_B, NaN outside the model's validity.
    """
    ref = REFERENCE_PELVIS_M
    res = resultant_force(2 * np.asarray(half_l, float), ref["C"], ref["H"], z, x,
                          strict=False)
    return np.asarray(res.magnitude, float)


def j2_values(half_l: ArrayLike, C: ArrayLike, H: ArrayLike, z: ArrayLike,
              x: float = CHART_X) -> FloatArray:
    """ϑR of charts J.2–J.6 [rad] (§2, ``ϑR = atan2(−R_z, R_x)``), NaN where invalid."""
    res = resultant_force(2 * np.asarray(half_l, float), C, H, z, x, strict=False)
    return np.asarray(res.theta_R, float)


def j7_values(angle: ArrayLike, R_bw: ArrayLike) -> FloatArray:
    """p_max r²/W_B of charts J.7–J.9 (§3.2) [dimensionless].

    Parameters
    ----------
    angle : array_like
        ϑR + ϑCE [rad]; in the frontal plane the stress depends on the sum only
        (ϑ_Ra = 90° − ϑCE − ϑR).
    R_bw : array_like
        |R|/W_B.
    """
    a, R = np.broadcast_arrays(np.asarray(angle, float), np.asarray(R_bw, float))
    r = 0.025  # any radius: p r² does not depend on it
    s = contact_stress_frontal(R, 0.0 * a, a, r, strict=False)
    return np.asarray(s.p_max, float) * r * r


def _bracket(grid: tuple[float, ...], v: float,
             rule: str = "interpolated") -> tuple[int, int, float, bool]:
    """Neighbouring drawn curves i, j of ``v`` and the weight of j; whether v is on the
    chart (else the two outermost curves are extrapolated, as a reader would). By the
    nearest rule the weight is 0 or 1: the nearer curve alone (off the chart, the
    outermost one)."""
    g = np.asarray(grid)
    inside = bool(g[0] - 1e-12 <= v <= g[-1] + 1e-12)
    j = int(np.clip(np.searchsorted(g, v), 1, len(g) - 1))
    i = j - 1
    w = float((v - g[i]) / (g[j] - g[i]))
    if rule == "nearest":
        w = float(w > 0.5)  # a tie goes to the lower curve, as chart_c does
    return i, j, w, inside


@dataclass(frozen=True)
class Reading:
    """The reading path through the nomograms and the direct computation.

    Attributes
    ----------
    inputs : dict
        l, C, H, z, x [m], theta_ce [rad], r [m], W_B [N].
    R_bw, theta_R, pr2_bw : float
        Values read off J.1 [1], J.2–J.6 [rad] and J.7–J.9 [1].
    p_max : float
        Nomogram estimate ``pr2_bw W_B / r²`` [Pa].
    chart_c : int
        Index into :data:`J2_C` of the chart nearest to C (the one drawn with the path).
    direct : dict
        R_bw, theta_R [rad], p_max [Pa] computed directly (with the patient's x).
    relative_difference : float
        ``(p_max − direct p_max) / direct p_max`` [1].
    off_chart : list of str
        Inputs beyond the drawn curves (read by extrapolation).
    rule : str
        Reading rule, one of :data:`RULES`.
    """

    inputs: dict[str, float]
    R_bw: float
    theta_R: float
    pr2_bw: float
    p_max: float
    chart_c: int
    direct: dict[str, float]
    relative_difference: float
    off_chart: list[str] = field(default_factory=list)
    rule: str = "interpolated"


def read_nomograms(l: float, C: float, H: float, z: float, theta_ce: float, r: float,
                   W_B: float, x: float = CHART_X, rule: str = "interpolated") -> Reading:
    """Estimate p_max from the nomograms, reading them as drawn (§7, §5.2.3.1).

    Parameters
    ----------
    l, C, H, z : float
        Interhip distance, pelvic width, pelvic height, trochanter z [m].
    theta_ce : float
        Centre-edge angle ϑCE [rad].
    r : float
        Femoral head radius [m].
    W_B : float
        Body weight [N].
    x : float, optional
        The patient's vertical trochanter coordinate [m]: used by the direct
        computation only (the charts are drawn at :data:`CHART_X`).
    rule : {"interpolated", "nearest"}, optional
        ``"nearest"``: the dissertation's rule, the nearest chart, panel and curve;
        ``"interpolated"`` (default): linear interpolation between the neighbours.

    Returns
    -------
    Reading

    Raises
    ------
    ValueError
        For an unknown rule.

    Notes
    -----
    Step 1: R/W_B from J.1 at l/2 on the curves z_i, z_j next to z, interpolated
    linearly in z (or the nearer curve). Step 2: ϑR from J.2–J.6 the same way,
    interpolated trilinearly in (C, H, z) between charts, panels and curves (or the
    nearest of each). Step 3: p_max r²/W_B from J.7–J.9 at ϑR + ϑCE on the curves next to
    R/W_B, interpolated linearly (or the nearer curve).
    """
    if rule not in RULES:
        raise ValueError(f"rule must be one of {', '.join(RULES)}, not {rule!r}")
    h = l / 2
    off: list[str] = []
    if not HALF_L[0] - 1e-12 <= h <= HALF_L[-1] + 1e-12:
        off.append("l")
    iz, jz, wz, ok = _bracket(J1_Z, z, rule)
    if not ok:
        off.append("z")
    r1 = j1_values(h, np.array([J1_Z[iz], J1_Z[jz]]))
    R_bw = float((1 - wz) * r1[0] + wz * r1[1])
    ic, jc, wc, ok = _bracket(J2_C, C, rule)
    if not ok:
        off.append("C")
    ih, jh, wh, ok = _bracket(J2_H, H, rule)
    if not ok:
        off.append("H")
    cc = np.array([J2_C[ic], J2_C[jc]])[:, None, None]
    hh = np.array([J2_H[ih], J2_H[jh]])[None, :, None]
    zz = np.array([J2_Z[iz], J2_Z[jz]])[None, None, :]
    t = j2_values(h, cc, hh, zz)
    w = (np.array([1 - wc, wc])[:, None, None] * np.array([1 - wh, wh])[None, :, None]
         * np.array([1 - wz, wz])[None, None, :])
    theta_R = float(np.sum(w * t))
    angle = theta_R + theta_ce
    lo, hi = np.radians(J7_RANGES_DEG[0][0]), np.radians(J7_RANGES_DEG[-1][1])
    if not lo - 1e-12 <= angle <= hi + 1e-12:
        off.append("theta_R + theta_ce")
    ir, jr, wr, ok = _bracket(J7_R_BW, R_bw, rule)
    if not ok:
        off.append("R_bw")
    p = j7_values(angle, np.array([J7_R_BW[ir], J7_R_BW[jr]]))
    pr2 = float((1 - wr) * p[0] + wr * p[1])
    p_max = pr2 * W_B / r**2
    f = resultant_force(l, C, H, z, x, strict=False)
    s = contact_stress_frontal(f.magnitude, f.theta_R, theta_ce, r, strict=False)
    direct = {"R_bw": float(f.magnitude), "theta_R": float(f.theta_R),
              "p_max": float(s.p_max) * W_B}
    rel = (p_max - direct["p_max"]) / direct["p_max"]
    nearest = int(np.argmin(np.abs(np.asarray(J2_C) - C)))
    return Reading({"l": l, "C": C, "H": H, "z": z, "x": x, "theta_ce": theta_ce, "r": r,
                    "W_B": W_B}, R_bw, theta_R, pr2, p_max, nearest, direct, float(rel), off,
                   rule)


def synthetic_cohort(n: int = 200, seed: int = 20040) -> dict[str, FloatArray]:
    """A synthetic cohort for the reading error, inside the drawn ranges [m, rad].

    Independent normal distributions (mean ± SD, then clipped to the charts): l/2
    8.5 ± 0.7 cm, C 5.0 ± 0.8 cm, H 13.5 ± 0.8 cm, z 6.0 ± 0.9 cm, x CHART_X ± 5 mm
    (clipped to ± 10 mm, the spread §7 quotes), ϑCE 32 ± 7° (≥ 10°), r 2.5 ± 0.2 cm.
    Hips outside the reduction model's validity are dropped.
    """
    rng = np.random.default_rng(seed)
    c = {
        "l": 2 * np.clip(rng.normal(0.085, 0.007, n), 0.05, 0.11),
        "C": np.clip(rng.normal(0.05, 0.008, n), 0.03, 0.07),
        "H": np.clip(rng.normal(0.135, 0.008, n), 0.12, 0.15),
        "z": np.clip(rng.normal(0.06, 0.009, n), 0.04, 0.08),
        "x": CHART_X + np.clip(rng.normal(0.0, 0.005, n), -0.01, 0.01),
        "theta_ce": np.radians(np.maximum(rng.normal(32.0, 7.0, n), 10.0)),
        "r": np.clip(rng.normal(0.025, 0.002, n), 0.02, 0.03),
    }
    ok = resultant_force(c["l"], c["C"], c["H"], c["z"], c["x"], strict=False).valid
    return {k: v[ok] for k, v in c.items()}


def reading_errors(cohort: dict[str, FloatArray], *, use_chart_x: bool = False,
                   W_B: float = 750.0, rule: str = "interpolated") -> FloatArray:
    """|relative difference| of the nomogram p_max from the direct one, per hip [1].

    With ``use_chart_x`` the direct computation uses :data:`CHART_X` too, which leaves
    the pure reading error between drawn curves; ``rule`` as in :func:`read_nomograms`.
    """
    out = []
    for i in range(len(cohort["l"])):
        x = CHART_X if use_chart_x else float(cohort["x"][i])
        v = [float(cohort[k][i]) for k in ("l", "C", "H", "z", "theta_ce", "r")]
        rd = read_nomograms(v[0], v[1], v[2], v[3], v[4], v[5], W_B, x, rule)
        out.append(abs(rd.relative_difference))
    return np.asarray(out)
