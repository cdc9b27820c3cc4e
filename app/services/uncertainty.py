"""How certain a hip's results are, in the clinician's units (docs/uncertainty.md).

:func:`uncertainty_dict` propagates the measurement uncertainty of a hip's inputs
(:func:`hipmodel.uncertainty.propagate`, defaults from the literature, overridable per
input in the clinician's units) and returns the ``uncertainty`` block of the result
contract: the standard uncertainties used, 95 % intervals, the probability of each
category of each criterion, each input's share of the variance of the peak stress, and
whether the reading is robust.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from hipmodel.uncertainty import DEFAULT_SIGMA, INPUTS, propagate

__all__ = ["ROBUST", "SIGMA_KEYS", "default_sigma", "uncertainty_dict"]

#: Clinician's key and factor to SI of each input's standard uncertainty.
SIGMA_KEYS: dict[str, tuple[str, float]] = {
    "l_mm": ("l", 1e-3), "c_mm": ("C", 1e-3), "h_mm": ("H", 1e-3), "z_mm": ("z", 1e-3),
    "x_mm": ("x", 1e-3), "r_mm": ("r", 1e-3), "ce_deg": ("theta_ce", math.pi / 180),
    "magnification_pct": ("magnification", 1e-2), "weight_kg": ("body_mass", 1.0),
}
_BY_INPUT = {v[0]: (k, v[1]) for k, v in SIGMA_KEYS.items()}
#: A category is robust when it holds in at least this fraction of the plausible
#: measurements (or in at most 1 − this): between, the reading could go either way.
ROBUST = 0.9


def default_sigma() -> dict[str, float]:
    """The default standard uncertainties in the clinician's units (mm, deg, %, kg)."""
    return {_BY_INPUT[k][0]: v / _BY_INPUT[k][1] for k, v in DEFAULT_SIGMA.items()}


def _interval(v: tuple[float, float] | None, f: float = 1.0) -> list[float] | None:
    return None if v is None else [v[0] * f, v[1] * f]


def uncertainty_dict(inputs: Mapping[str, Any],
                     sigma: Mapping[str, float] | None = None) -> dict[str, Any]:
    """The ``uncertainty`` block of one hip.

    Parameters
    ----------
    inputs : mapping
        ``l_mm, c_mm, h_mm, z_mm, x_mm, r_mm, ce_deg`` and optional ``weight_kg`` (the
        :class:`~app.schemas.inputs.HipInputs` fields, clinician's units).
    sigma : mapping, optional
        Standard uncertainties overriding the defaults, keys of :data:`SIGMA_KEYS`
        (mm, deg, %, kg).

    Returns
    -------
    dict
        ``method``, ``n_samples``, ``seed``, ``sigma`` (clinician's units), ``intervals``
        (``R_bw``, ``theta_R_deg``, ``pmax_bw``, ``pmax_mpa`` with a body mass,
        ``gradient_index_bw``, ``functional_angle_deg``: [2.5th, 97.5th percentile]),
        ``probabilities`` (criterion → category → fraction), ``overall`` (reading →
        fraction), ``shares`` (input → share of the variance of p_max, sum 1),
        ``not_evaluable`` (fraction the stress model cannot describe), ``robust`` (the
        most probable overall reading holds in ≥ 90 % of the draws), ``basis``
        (``"intact"``: a necrosis is not propagated), ``note``.

    Raises
    ------
    ValueError
        An unknown, negative or non-finite uncertainty (the message names the key).
    hipmodel.validation.InputRangeError
        A nominal input outside its range.
    """
    si: dict[str, float] = {}
    for key, value in (sigma or {}).items():
        if key not in SIGMA_KEYS:
            raise ValueError(f"uncertainty.sigma.{key}: unknown input; one of "
                             f"{', '.join(SIGMA_KEYS)}")
        v = float(value)
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"uncertainty.sigma.{key} must be a finite number ≥ 0")
        name, factor = SIGMA_KEYS[key]
        si[name] = v * factor
    mass = inputs.get("weight_kg")
    u = propagate(float(inputs["l_mm"]) * 1e-3, float(inputs["c_mm"]) * 1e-3,
                  float(inputs["h_mm"]) * 1e-3, float(inputs["z_mm"]) * 1e-3,
                  float(inputs["x_mm"]) * 1e-3, float(inputs["r_mm"]) * 1e-3,
                  math.radians(float(inputs["ce_deg"])),
                  body_mass=None if mass is None else float(mass), sigma=si)
    iv = u.intervals
    deg = 180 / math.pi
    intervals = {"R_bw": _interval(iv.get("R_bw")),
                 "theta_R_deg": _interval(iv.get("theta_R"), deg),
                 "pmax_bw": _interval(iv.get("pmax_bw")),
                 "gradient_index_bw": _interval(iv.get("gradient_index_bw")),
                 "functional_angle_deg": _interval(iv.get("functional_angle"), deg)}
    if mass is not None:
        intervals["pmax_mpa"] = _interval(iv.get("pmax_pa"), 1e-6)
    top = max(u.overall.values())
    return {
        "method": "monte_carlo",
        "n_samples": u.n_samples,
        "seed": u.seed,
        "sigma": {_BY_INPUT[k][0]: u.sigma[k] / _BY_INPUT[k][1] for k in INPUTS
                  if mass is not None or k != "body_mass"},
        "intervals": intervals,
        "probabilities": u.probabilities,
        "overall": u.overall,
        "shares": {_BY_INPUT[k][0]: v for k, v in u.shares.items()
                   if mass is not None or k != "body_mass"},
        "not_evaluable": u.not_evaluable,
        "robust": top >= ROBUST,
        "basis": "intact",
        "note": ("95 % intervals and probabilities over plausible measurements of the same "
                 "hip (measurement error of each input and of the film's magnification); "
                 "a necrosis is not propagated."),
    }
