"""How certain each result is: the measurement uncertainty of the inputs propagated
through the reduction model and the contact-stress model (docs/uncertainty.md).

A hip's seven radiograph parameters are measured by hand on a magnified film. Each input
carries a standard uncertainty; lengths share one more, the film's magnification (a
common scale factor that stretches l, C, H, z, x and r together and leaves angles
alone). :func:`propagate` draws plausible measurements (Monte Carlo, a fixed seed, normal
errors truncated to the physiological ranges), computes every one with
:func:`hipmodel.analysis.analyse_batch` (numpy engine: the same numbers with and without
numba), and reports

* 95 % intervals (2.5th and 97.5th percentiles) of R/W_B, ϑR, p_max/W_B (and p_max in
  Pa with a body mass), G_p/W_B and ϑ_F;
* the probability of each category of each criterion of :func:`hipmodel.indices.classify`
  over the plausible measurements (a stress criterion is "not evaluated" where the stress
  model cannot describe a sample);
* each input's share of the variance of p_max: the variance with only that input
  perturbed (one at a time, the same draws), divided by the sum over the inputs —
  first-order shares, interactions not apportioned.

Everything is SI inside (m, rad, kg, Pa). The same inputs and seed give the same numbers.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hipmodel.analysis import analyse_batch
from hipmodel.indices import (
    CARTILAGE_DAMAGE_THRESHOLD_PA,
    CE_BORDERLINE_DEG,
    CE_DYSPLASTIC_DEG,
    GRAVITY,
    PEAK_STRESS_THRESHOLD_BW,
)
from hipmodel.validation import PARAMETERS, check_range

__all__ = ["DEFAULT_SIGMA", "INPUTS", "SEED", "N_SAMPLES", "Uncertainty", "propagate"]

#: Inputs of the propagation, in order: the seven radiograph parameters, the film's
#: magnification (a common relative scale of every length [1]) and the body mass.
INPUTS = ("l", "C", "H", "z", "x", "r", "theta_ce", "magnification", "body_mass")

_KEYS = {"l": "l_mm", "C": "c_mm", "H": "h_mm", "z": "z_mm", "x": "x_mm", "r": "r_mm",
         "theta_ce": "ce_deg", "body_mass": "weight_kg"}

#: Default standard uncertainties [m, rad, 1, kg] (docs/uncertainty.md gives the sources):
#: a distance between two hand-placed landmarks 2.2 mm (a point's 95 % limits of agreement
#: between observers ±3 mm, so 1.5 mm per point, √2 for two points); r 0.5 mm (a circle
#: fitted to the head contour, the most reliable radiographic measure; our assumption);
#: ϑCE 3.1° (between observers 95 % within ±6°); magnification 2.3 % (the RMS scale error
#: of a fixed-factor correction, 1.65 ± 1.59 %); body mass 1 kg (a scale; our assumption).
DEFAULT_SIGMA: dict[str, float] = {
    "l": 2.2e-3, "C": 2.2e-3, "H": 2.2e-3, "z": 2.2e-3, "x": 2.2e-3, "r": 0.5e-3,
    "theta_ce": float(np.radians(3.1)), "magnification": 0.023, "body_mass": 1.0,
}
#: Seed of the draws: fixed, so the same request gives the same numbers.
SEED = 20040
#: Plausible measurements drawn per propagation.
N_SAMPLES = 4000

@dataclass(frozen=True)
class Uncertainty:
    """The uncertainty of one hip's results.

    Attributes
    ----------
    sigma : dict
        Standard uncertainty of each input of :data:`INPUTS` [m, rad, 1, kg].
    n_samples : int
        Plausible measurements drawn; ``seed`` the seed of the draws.
    intervals : dict
        Result → (2.5th, 97.5th percentile) over the samples where it is defined:
        ``R_bw`` [1], ``theta_R`` [rad], ``pmax_bw`` [m⁻²], ``pmax_pa`` [Pa, only with a
        body mass], ``gradient_index_bw`` [m⁻³], ``functional_angle`` [rad].
    probabilities : dict
        Criterion (``centre_edge_angle``, ``stress_gradient``, ``peak_stress``) →
        category → fraction of the samples [1]; each criterion's fractions sum to 1.
    overall : dict
        Overall reading (``normal``, ``borderline``, ``dysplastic``, ``at_risk``,
        ``incomplete``) → fraction of the samples [1].
    shares : dict
        Input → share of the variance of the peak stress [1] (sum 1; inputs with zero
        uncertainty have share 0). The peak stress in Pa with a body mass, else p/W_B.
    not_evaluable : float
        Fraction of the samples the stress model cannot describe [1].
    """

    sigma: dict[str, float]
    n_samples: int
    seed: int
    intervals: dict[str, tuple[float, float]]
    probabilities: dict[str, dict[str, float]]
    overall: dict[str, float]
    shares: dict[str, float] = field(default_factory=dict)
    not_evaluable: float = 0.0


def _draw(nominal: dict[str, float | None], sigma: dict[str, float], which: tuple[str, ...],
          n: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``n`` plausible measurements: normal errors on the inputs in ``which`` (the others
    at their nominal value), rows outside the physiological ranges drawn again."""
    out: dict[str, list[np.ndarray]] = {k: [] for k in _KEYS}
    have = 0
    for _ in range(50):  # truncation keeps at least half the rows but for extreme inputs
        m = max(2 * (n - have), 64)
        scale = 1.0 + (rng.standard_normal(m) * sigma["magnification"]
                       if "magnification" in which else 0.0)
        rows: dict[str, np.ndarray] = {}
        for k in _KEYS:
            value = nominal.get(k)
            if value is None:
                continue
            v = np.full(m, value, dtype=float)
            if k in which and sigma[k] > 0:
                v = v + rng.standard_normal(m) * sigma[k]
            if k not in ("theta_ce", "body_mass"):
                v = v * scale
            rows[k] = v
        ok = np.ones(m, dtype=bool)
        for k, v in rows.items():
            p = PARAMETERS[_KEYS[k]]
            c = v / p.si_factor
            ok &= (c >= p.minimum) & (c <= p.maximum)
        take = np.flatnonzero(ok)[: n - have]
        for k, v in rows.items():
            out[k].append(v[take])
        have += take.size
        if have == n:
            break
    if have < n:
        raise ValueError("the uncertainty reaches beyond the physiological ranges for "
                         "most plausible measurements; give smaller uncertainties")
    return {k: np.concatenate(v) for k, v in out.items() if v}


def _compute(s: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    res = analyse_batch(s["l"], s["C"], s["H"], s["z"], s["x"], s["r"], s["theta_ce"],
                        engine="numpy")
    f, st = res.force, res.stress
    out = {"R_bw": np.asarray(f.magnitude, float), "theta_R": np.asarray(f.theta_R, float),
           "pmax_bw": np.asarray(st.p_max, float),
           "gradient_index_bw": np.asarray(st.gradient_index, float),
           "functional_angle": np.asarray(st.functional_angle, float),
           "valid": np.asarray(res.valid, bool), "force_valid": np.asarray(f.valid, bool)}
    if "body_mass" in s:
        out["pmax_pa"] = out["pmax_bw"] * s["body_mass"] * GRAVITY
    return out


def _fractions(labels: np.ndarray, categories: tuple[str, ...]) -> dict[str, float]:
    return {c: float(np.mean(labels == c)) for c in categories}


def _categories(s: dict[str, np.ndarray], r: dict[str, np.ndarray],
                with_mass: bool) -> tuple[dict[str, dict[str, float]], dict[str, float]]:
    ce = np.degrees(s["theta_ce"])
    ce_cat = np.where(ce < CE_DYSPLASTIC_DEG, "dysplastic",
                      np.where(ce < CE_BORDERLINE_DEG, "borderline", "normal"))
    ok = r["valid"]
    gp_cat = np.where(~ok, "not_evaluated",
                      np.where(r["gradient_index_bw"] > 0, "dysplastic", "normal"))
    peak = r["pmax_pa"] > CARTILAGE_DAMAGE_THRESHOLD_PA if with_mass else (
        r["pmax_bw"] > PEAK_STRESS_THRESHOLD_BW)
    pk_cat = np.where(~ok, "not_evaluated", np.where(peak, "at_risk", "normal"))
    sev = np.where(pk_cat == "at_risk", 3, np.where(
        (ce_cat == "dysplastic") | (gp_cat == "dysplastic"), 2,
        np.where(ce_cat == "borderline", 1, 0)))
    names = np.array(["normal", "borderline", "dysplastic", "at_risk"])
    overall = np.where(ok, names[sev], "incomplete")
    probs = {"centre_edge_angle": _fractions(ce_cat, ("dysplastic", "borderline", "normal")),
             "stress_gradient": _fractions(gp_cat, ("dysplastic", "normal", "not_evaluated")),
             "peak_stress": _fractions(pk_cat, ("at_risk", "normal", "not_evaluated"))}
    return probs, _fractions(overall, ("normal", "borderline", "dysplastic", "at_risk",
                                       "incomplete"))


def propagate(l: float, C: float, H: float, z: float, x: float, r: float, theta_ce: float,
              *, body_mass: float | None = None, sigma: dict[str, float] | None = None,
              n: int = N_SAMPLES, seed: int = SEED) -> Uncertainty:
    """Propagate the measurement uncertainty of one hip's inputs to its results.

    Parameters
    ----------
    l, C, H, z, x, r : float
        Radiograph parameters [m] (as for :func:`hipmodel.analysis.analyse_hip`).
    theta_ce : float
        Centre-edge angle [rad].
    body_mass : float, optional
        Body mass [kg]: adds p_max in Pa and judges the peak stress against 2 MPa (else
        p/W_B against 2912.5 m⁻², as :func:`hipmodel.indices.classify`).
    sigma : dict, optional
        Standard uncertainties overriding :data:`DEFAULT_SIGMA`, keys of :data:`INPUTS`
        [m, rad, 1, kg]; 0 removes an input's uncertainty.
    n : int, optional
        Samples drawn (default :data:`N_SAMPLES`, at least 100).
    seed : int, optional
        Seed of the draws (default :data:`SEED`).

    Returns
    -------
    Uncertainty

    Raises
    ------
    hipmodel.validation.InputRangeError
        A nominal input outside its physiological range.
    ValueError
        An unknown, negative or non-finite uncertainty, fewer than 100 samples, or
        uncertainties that put most draws outside the physiological ranges.

    Examples
    --------
    Hip A of Daniel 2004 (Tab. 5.5), 70 kg: the published 2.46 MPa lies in the interval.

    >>> u = propagate(0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225,
    ...               float(np.radians(32.0)), body_mass=70.0)
    >>> lo, hi = u.intervals["pmax_pa"]
    >>> bool(lo < 2.46e6 < hi), round(sum(u.shares.values()), 12)
    (True, 1.0)
    """
    nominal: dict[str, float | None] = {"l": l, "C": C, "H": H, "z": z, "x": x, "r": r,
                                        "theta_ce": theta_ce, "body_mass": body_mass}
    for k, key in _KEYS.items():
        value = nominal[k]
        if value is not None:
            check_range(key, value)
    sig = dict(DEFAULT_SIGMA)
    for k, v in (sigma or {}).items():
        if k not in sig:
            raise ValueError(f"unknown input {k!r} of the uncertainty; one of "
                             f"{', '.join(INPUTS)}")
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"the uncertainty of {k} must be a finite number ≥ 0")
        sig[k] = float(v)
    if n < 100:
        raise ValueError("at least 100 samples are needed for a 95 % interval")
    with_mass = body_mass is not None
    active = tuple(k for k in INPUTS if sig[k] > 0 and (with_mass or k != "body_mass"))
    samples = _draw(nominal, sig, active, n, np.random.default_rng(seed))
    res = _compute(samples)
    intervals: dict[str, tuple[float, float]] = {}
    for name in ("R_bw", "theta_R", "pmax_bw", "pmax_pa", "gradient_index_bw",
                 "functional_angle"):
        if name not in res:
            continue
        got = res[name][res["force_valid" if name in ("R_bw", "theta_R") else "valid"]]
        if got.size:
            lo, hi = np.percentile(got, [2.5, 97.5])
            intervals[name] = (float(lo), float(hi))
    probs, overall = _categories(samples, res, with_mass)
    peak = "pmax_pa" if with_mass else "pmax_bw"
    var: dict[str, float] = {}
    for i, k in enumerate(INPUTS):
        if k not in active:
            var[k] = 0.0
            continue
        one = _compute(_draw(nominal, sig, (k,), n, np.random.default_rng(seed + 1 + i)))
        vals = one[peak][one["valid"]]
        var[k] = float(np.var(vals)) if vals.size > 1 else 0.0
    total = sum(var.values())
    shares = {k: (v / total if total > 0 else 0.0) for k, v in var.items()}
    return Uncertainty(sig, n, seed, intervals, probs, overall, shares,
                       float(np.mean(~res["valid"])))
