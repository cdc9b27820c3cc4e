"""The physiognomic cup (docs/cup.md): a cup with a fixed hole against the intact cup,
for one measured force or an activity, as the JSON shared by the API, the page and the CLI.

Inputs in the clinician's units: the hole (angular radius ϑ0, angle of its centre from the
cup's pole ϑH, azimuth from the medial meridian φH, all in degrees), the orientation of
the acetabulum (β, γ [deg], §3.4), the radius r [mm] and the force on the femoral head in
the pelvic frame of Bergmann 2001 (x medial, y anterior, z superior) in % body weight —
one force, or a series read like the activity CSV (:mod:`app.services.activity`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from hipmodel.cup import DEFAULT_HOLE, REASONS, CupHole, CupResult, cup_stress, cup_stress_single

__all__ = ["CupSettings", "DEFAULTS", "MAX_CUP_SAMPLES", "FRAME", "AZIMUTH",
           "force_json", "activity_json", "compute_force", "compute_activity"]

#: Largest activity evaluated with the hole (each sample is a small Newton solve, about
#: 1.5 ms: 5000 samples take some 8 s).
MAX_CUP_SAMPLES = 5000
FRAME = "pelvic (Bergmann 2001): x medial, y anterior, z superior"
AZIMUTH = ("about the cup's pole from the medial meridian (0° medial; 90° the superior "
           "side for the published orientations; 180° lateral)")


@dataclass(frozen=True)
class CupSettings:
    """The cup, in clinical units: hole [deg], orientation [deg], radius [mm]."""

    hole_size_deg: float = round(math.degrees(DEFAULT_HOLE.size), 6)
    hole_theta_deg: float = round(math.degrees(DEFAULT_HOLE.theta), 6)
    hole_phi_deg: float = round(math.degrees(DEFAULT_HOLE.phi), 6)
    beta_deg: float = 49.4
    gamma_deg: float = 70.3
    r_mm: float = 27.0

    def hole(self) -> CupHole:
        """The hole in SI (rad)."""
        return CupHole(math.radians(self.hole_size_deg), math.radians(self.hole_theta_deg),
                       math.radians(self.hole_phi_deg))

    def kwargs(self) -> dict[str, float]:
        """Orientation and radius for :func:`hipmodel.cup.cup_stress` (rad, m)."""
        return {"beta": math.radians(self.beta_deg), "gamma": math.radians(self.gamma_deg),
                "r": self.r_mm / 1000.0}

    def json(self) -> dict[str, Any]:
        return {"hole": {"size_deg": self.hole_size_deg, "theta_deg": self.hole_theta_deg,
                         "phi_deg": self.hole_phi_deg},
                "beta_deg": self.beta_deg, "gamma_deg": self.gamma_deg, "r_mm": self.r_mm,
                "force_unit": "% body weight", "frame": FRAME, "azimuth": AZIMUTH}


DEFAULTS = CupSettings()


def _f(v: float, digits: int | None = None) -> float | None:
    v = float(v)
    if not math.isfinite(v):
        return None
    return round(v, digits) if digits is not None else v


def _deg(v: float) -> float | None:
    return _f(math.degrees(v)) if math.isfinite(v) else None


def _cup(s: Any, i: int) -> dict[str, Any]:
    d: dict[str, Any] = {"pmax_bw": _f(s.p_max[i]), "p0_bw": _f(s.p0[i]),
                         "pole_theta_a_deg": _deg(s.theta_a[i]),
                         "pole_phi_a_deg": _deg(s.phi_a[i]),
                         "pole_in_hole": bool(s.pole_in_hole[i]),
                         "hole_unloaded": bool(s.hole_unloaded[i]), "valid": bool(s.valid[i])}
    if not s.valid[i]:
        d["reason"] = str(s.reason[i])
        d["message"] = REASONS.get(str(s.reason[i]), str(s.reason[i]))
    return d


def _sample(res: CupResult, i: int) -> dict[str, Any]:
    ratio = res.pmax_ratio[i]
    return {
        "R_bw": _f(res.R_bw[i]),
        "theta_Ra_deg": _deg(res.theta_ra[i]),
        "phi_Ra_deg": _deg(res.phi_ra[i]),
        "intact": _cup(res.intact, i),
        "with_hole": _cup(res.hole, i),
        "pmax_ratio": _f(ratio),
        "pmax_change_pct": _f(100.0 * (ratio - 1.0)),
        "pole_shift_deg": _deg(res.pole_shift[i]),
        "hole_margin_deg": _deg(res.hole_margin[i]),
        "valid": bool(res.intact.valid[i] and res.hole.valid[i]),
    }


def force_json(res: CupResult, settings: CupSettings, force_pbw: list[float]) -> dict[str, Any]:
    """JSON of one force: ``kind``, ``settings``, ``force_pbw`` and ``result`` (intact,
    with_hole, pmax_ratio, pmax_change_pct, pole_shift_deg, hole_margin_deg ...)."""
    return {"kind": "force", "settings": settings.json(),
            "force_pbw": [float(v) for v in force_pbw], "result": _sample(res, 0)}


def _maximum(t: np.ndarray, values: np.ndarray) -> dict[str, Any] | None:
    if not np.isfinite(values).any():
        return None
    i = int(np.nanargmax(values))
    return {"index": i, "t": float(t[i]), "value": float(values[i])}


def activity_json(res: CupResult, settings: CupSettings, t: np.ndarray,
                  time_column: str = "t") -> dict[str, Any]:
    """JSON of an activity: ``samples`` (``t`` and the keys of one force's ``result``),
    ``maxima`` (largest p_max/W_B intact and with the hole, largest ratio: ``index``,
    ``t``, ``value``) and ``invalid_samples``."""
    samples = []
    for i in range(len(t)):
        s = _sample(res, i)
        samples.append({"t": _f(t[i]), **s})
    return {
        "kind": "activity",
        "settings": {**settings.json(), "time_column": time_column},
        "samples": samples,
        "maxima": {"intact_pmax_bw": _maximum(t, res.intact.p_max),
                   "with_hole_pmax_bw": _maximum(t, res.hole.p_max),
                   "pmax_ratio": _maximum(t, res.pmax_ratio)},
        "invalid_samples": int(sum(not s["valid"] for s in samples)),
    }


def compute_force(force_pbw: list[float], settings: CupSettings) -> tuple[CupResult,
                                                                          dict[str, Any]]:
    """One force [% BW, pelvic frame]; raises :class:`hipmodel.validation.
    ModelDomainError` when either cup is outside the model's validity."""
    F = np.asarray(force_pbw, dtype=float) / 100.0
    res = cup_stress_single(F, settings.hole(), **settings.kwargs())
    return res, force_json(res, settings, force_pbw)


def compute_activity(t: ArrayLike, F_pbw: ArrayLike, settings: CupSettings,
                     time_column: str = "t") -> tuple[CupResult, dict[str, Any]]:
    """A force series [% BW, pelvic frame]; samples outside the validity are marked.
    Raises :class:`ValueError` beyond :data:`MAX_CUP_SAMPLES` samples, and
    :class:`hipmodel.validation.ModelDomainError` for a hole beyond the rim."""
    t = np.asarray(t, dtype=float).reshape(-1)
    if len(t) > MAX_CUP_SAMPLES:
        raise ValueError(f"at most {MAX_CUP_SAMPLES} samples for the cup, got {len(t)}")
    if np.shape(F_pbw) != (len(t), 3):
        raise ValueError(f"need one force (3 components) per sample, got {np.shape(F_pbw)} "
                         f"for {len(t)} samples")
    res = cup_stress(np.asarray(F_pbw, dtype=float) / 100.0, settings.hole(),
                     **settings.kwargs())
    return res, activity_json(res, settings, t, time_column)
