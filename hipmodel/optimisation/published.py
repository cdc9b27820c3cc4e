"""Daniel (2004), Tab. 5.1 — every published row — and its comparison with ours.

A row is *reproduced* when R_x, R_y, R_z and |R| all agree within
:data:`R_TOLERANCE_BW` (0.02 W_B, the rounding of the table plus solver noise); the
synergism index S is judged separately with :data:`S_TOLERANCE` because it depends on
the whole force pattern, which R hardly constrains (most force passes through the same
trochanteric insertion, so the moment balance nearly fixes R). Where a row is not
reproduced, :data:`REASONS` says why, from checks documented in docs/optimisation.md.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hipmodel.optimisation.problem import OptimisationResult

__all__ = ["PUBLISHED_TABLE_5_1", "R_TOLERANCE_BW", "S_TOLERANCE", "REASONS",
           "Comparison", "compare_published"]

#: Daniel (2004), Tab. 5.1, whole: by (model, criterion id), R/W_B components
#: (x, y, z) in the model frame and |R|/W_B [1], synergism index S [1], as printed.
PUBLISHED_TABLE_5_1: dict[tuple[str, str], tuple[float, float, float, float, float]] = {
    ("9", "F1"): (2.24, 0.12, -0.27, 2.26, 0.77),
    ("9", "F2"): (2.26, 0.05, -0.43, 2.31, 4.46),
    ("9", "F3"): (2.26, 0.04, -0.43, 2.3, 4.29),
    ("9", "F4"): (2.26, 0.05, -0.43, 2.3, 4.27),
    ("9", "F5"): (2.26, 0.05, -0.42, 2.3, 4.28),
    ("9", "F6"): (2.27, 0.05, -0.42, 2.3, 4.28),
    ("9", "F7"): (2.27, 0.05, -0.42, 2.31, 4.28),
    ("9", "sigma1"): (2.4, 0.12, -0.29, 2.43, 0.27),
    ("9", "sigma2"): (2.35, 0.09, -0.34, 2.38, 3.71),
    ("9", "sigma3"): (2.33, 0.08, -0.36, 2.36, 4.38),
    ("9", "sigma4"): (2.33, 0.08, -0.37, 2.36, 4.73),
    ("9", "sigma5"): (2.33, 0.08, -0.37, 2.36, 4.95),
    ("9", "sigma6"): (2.32, 0.08, -0.36, 2.35, 5.11),
    ("9", "sigma7"): (2.32, 0.08, -0.37, 2.35, 5.23),
    ("9", "F_Fmax1"): (2.4, 0.12, -0.29, 2.42, 1.15),
    ("9", "F_Fmax2"): (2.27, 0.05, -0.43, 2.31, 4.46),
    ("9", "F_Mmax1"): (2.4, 0.12, -0.29, 2.43, 0.27),
    ("9", "F_Mmax2"): (2.34, 0.1, -0.33, 2.36, 3.68),
    ("9", "My_F_Mmax1"): (2.4, 0.12, -0.29, 2.43, 0.27),
    ("9", "My_F_Mmax2"): (2.34, 0.1, -0.33, 2.36, 3.68),
    ("9", "R_lin"): (2.24, 0.12, -0.27, 2.26, 0.77),
    ("9", "R_nonlin"): (2.15, -0.04, -0.45, 2.2, 0.83),
    ("9", "double_lp"): (2.3, 0.09, -0.35, 2.33, 5.17),
    ("9", "soft_saturation"): (2.27, 0.05, -0.43, 2.31, 4.46),
    ("9", "gto_lin"): (2.26, -0.02, -0.48, 2.31, 0.09),
    ("9", "gto_nonlin1"): (2.32, 0.08, -0.35, 2.34, 3.18),
    ("9", "gto_nonlin2"): (2.25, 0.07, -0.36, 2.28, 3.12),
    ("27", "F1"): (2.49, 0.24, -0.28, 2.51, 0.89),
    ("27", "F2"): (2.72, 0.24, -0.4, 2.76, 3.43),
    ("27", "F3"): (2.82, 0.23, -0.38, 2.85, 3.44),
    ("27", "F4"): (2.85, 0.24, -0.37, 2.88, 3.48),
    ("27", "F5"): (2.85, 0.24, -0.36, 2.88, 3.5),
    ("27", "F6"): (2.87, 0.24, -0.36, 2.9, 3.47),
    ("27", "F7"): (2.87, 0.24, -0.35, 2.91, 3.48),
    ("27", "sigma1"): (2.71, 0.3, -0.3, 2.75, 1.72),
    ("27", "sigma2"): (2.81, 0.26, -0.37, 2.85, 4.47),
    ("27", "sigma3"): (2.87, 0.26, -0.37, 2.9, 6.07),
    ("27", "sigma4"): (2.9, 0.27, -0.37, 2.93, 7.02),
    ("27", "sigma5"): (2.91, 0.27, -0.36, 2.94, 7.6),
    ("27", "sigma6"): (2.92, 0.28, -0.36, 2.95, 7.92),
    ("27", "sigma7"): (2.92, 0.28, -0.35, 2.95, 8.09),
    ("27", "F_Fmax1"): (2.71, 0.3, -0.3, 2.75, 1.72),
    ("27", "F_Fmax2"): (2.99, 0.23, -0.3, 3.01, 3.88),
    ("27", "F_Mmax1"): (2.71, 0.3, -0.3, 2.75, 1.72),
    ("27", "F_Mmax2"): (2.74, 0.26, -0.35, 2.78, 4.33),
    ("27", "My_F_Mmax1"): (21.94, 1.97, -2.66, 22.19, 10.31),
    ("27", "My_F_Mmax2"): (12.98, 1.25, -1.54, 13.13, 7.07),
    ("27", "R_lin"): (2.49, 0.24, -0.28, 2.51, 0.89),
    ("27", "R_nonlin"): (2.46, 0.25, -0.27, 2.49, 0.74),
    ("27", "double_lp"): (2.62, 0.26, -0.44, 2.67, 7.97),
    ("27", "soft_saturation"): (2.55, 0.25, -0.4, 2.59, 3.63),
    ("27", "gto_lin"): (2.51, 0.28, -0.56, 2.59, 0.69),
    ("27", "gto_nonlin1"): (2.6, 0.23, -0.47, 2.66, 2.57),
    ("27", "gto_nonlin2"): (2.49, 0.26, -0.38, 2.54, 2.92),
}

#: Tolerance on R_x, R_y, R_z and |R| for a reproduced row [W_B].
R_TOLERANCE_BW = 0.02
#: Tolerance on the synergism index S, judged separately [1].
S_TOLERANCE = 0.1

_MMAX_READING = (
    "the published numbers follow M_max,i = σ_max A_i (r_i × e_i) (the moment at the force "
    "bound) instead of the stated F_max,i (r_i × e_i) with Brand's F_max: with that reading "
    "we get {alt} (docs/optimisation.md)")
_LOCAL = ("concave criterion: its minimum lies on a vertex of the feasible polytope; our "
          "{how}; the published spread pattern (S = {s_pub}) is a local optimum of the "
          "original solver (docs/optimisation.md)")

#: Why a published row is not reproduced (R outside 0.02 W_B, or S outside
#: :data:`S_TOLERANCE`), by (model, criterion id). Checked by tests/hipmodel.
REASONS: dict[tuple[str, str], str] = {
    ("9", "F_Mmax1"): "R agrees; S differs because the force pattern differs (R hardly "
        "depends on it): " + _MMAX_READING.format(alt="S = 0.26, the published 0.27"),
    ("9", "My_F_Mmax1"): "identical to F/Mmax on 9 muscles (every M_y has the sign of the "
        "required moment), as published; S: " + _MMAX_READING.format(alt="S = 0.26"),
    ("9", "F_Mmax2"): _MMAX_READING.format(alt="R = (2.35, 0.10, −0.33), |R| = 2.37, S = 3.46"),
    ("9", "My_F_Mmax2"): "R agrees; S: " + _MMAX_READING.format(
        alt="R = (2.33, 0.09, −0.34), |R| = 2.35, S = 3.64, the published 3.68"),
    ("27", "F_Mmax2"): _MMAX_READING.format(alt="R = (2.74, 0.25, −0.35), |R| = 2.77"),
    ("27", "My_F_Mmax1"): "with the sign read as in docs/optimisation.md (adductor force "
        "rewarded) the optimum co-contracts abductors and adductors up to ~20 W_B, as "
        "published; the remaining gap: " + _MMAX_READING.format(alt="|R| = 21.5, S = 10.2"),
    ("27", "My_F_Mmax2"): "indefinite criterion (convex abductor terms, concave adductor "
        "terms): ours is the best feasible point of nine SLSQP starts and the vertex of the "
        "linear My criterion, not a proven optimum; the published |R| = 13.1 W_B is "
        "another local optimum of the same co-contraction",
    ("9", "F_Fmax2"): "convex criterion, our interior-point optimum is global; the published "
        "row repeats its F^2 row exactly, as if every F_max were equal",
    ("27", "F_Fmax2"): "convex criterion, our interior-point optimum is global with the "
        "F_max of muscles27.csv; the published row is not identified",
    ("9", "R_lin"): "the published row repeats its F^1 row; it is not the minimum of "
        "|R_x| + |R_y| + |R_z| (2.63 W_B for the published R, 2.58 W_B for ours)",
    ("27", "R_lin"): "the published row repeats its F^1 row; it is not the minimum of "
        "|R_x| + |R_y| + |R_z| (3.01 W_B for the published R, 2.98 W_B for ours)",
    ("9", "double_lp"): "our two LPs are exact (max σ = 0.093 MPa, then min Σ F_i; Σ σ_i or "
        "Σ F_i/F_max,i in the second stage give the same pattern); the published pattern "
        "(S = 5.17) is not identified",
    ("27", "double_lp"): "our two LPs are exact (max σ = 0.082 MPa, then min Σ F_i; Σ σ_i or "
        "Σ F_i/F_max,i in the second stage give the same pattern); the published pattern "
        "is not identified",
    ("9", "soft_saturation"): "convex criterion, our interior-point optimum is global; the "
        "published row repeats its F^2 row exactly",
    ("27", "soft_saturation"): "convex criterion, our interior-point optimum is global; the "
        "published row cannot be an optimum of the stated criterion",
    ("9", "gto_nonlin1"): _LOCAL.format(how="optimum is proven by enumerating every vertex",
                                        s_pub="3.18"),
    ("27", "gto_nonlin1"): _LOCAL.format(how="result is the best of eight vertex-to-vertex "
                                         "descents (27 muscles are too many to enumerate)",
                                         s_pub="2.57"),
    ("9", "gto_nonlin2"): _LOCAL.format(how="optimum is proven by enumerating every vertex",
                                        s_pub="3.12"),
    ("27", "gto_nonlin2"): _LOCAL.format(how="result is the best of eight vertex-to-vertex "
                                         "descents (27 muscles are too many to enumerate)",
                                         s_pub="2.92"),
}


@dataclass(frozen=True)
class Comparison:
    """One of our results beside its published row.

    Attributes
    ----------
    published : tuple of float
        R_x, R_y, R_z, |R| [W_B] and S [1] as printed.
    ours : tuple of float
        The same quantities of our result.
    reproduced : bool
        R_x, R_y, R_z and |R| all within :data:`R_TOLERANCE_BW`.
    s_reproduced : bool
        S within :data:`S_TOLERANCE`.
    reason : str or None
        Why not (None when both agree).
    """

    published: tuple[float, float, float, float, float]
    ours: tuple[float, float, float, float, float]
    reproduced: bool
    s_reproduced: bool
    reason: str | None


def compare_published(result: OptimisationResult) -> Comparison | None:
    """Compare a reference-geometry result with Daniel (2004), Tab. 5.1.

    Parameters
    ----------
    result : OptimisationResult
        A result on the reference geometry of the published scripts (the caller knows
        the geometry; a patient-scaled result has no published row to compare with).

    Returns
    -------
    Comparison or None
        None when the table has no row for the model and criterion.

    Examples
    --------
    >>> from hipmodel.optimisation import optimise
    >>> c = compare_published(optimise("9", "F1"))
    >>> c.reproduced, c.s_reproduced, c.reason
    (True, True, None)
    """
    pub = PUBLISHED_TABLE_5_1.get((result.model, result.criterion))
    if pub is None:
        return None
    x, y, z = (float(v) for v in result.R_bw)
    ours = (x, y, z, float(result.R_bw_magnitude), float(result.synergism_index))
    # A 1e-9 margin so that a difference of exactly the tolerance counts as agreement.
    diff = np.abs(np.subtract(ours, pub))
    reproduced = bool(np.all(diff[:4] <= R_TOLERANCE_BW + 1e-9))
    s_ok = bool(diff[4] <= S_TOLERANCE + 1e-9)
    reason = None
    if not (reproduced and s_ok):
        reason = REASONS.get((result.model, result.criterion),
                             "not explained yet (no documented reason for this row)")
    return Comparison(pub, ours, reproduced, s_ok, reason)
