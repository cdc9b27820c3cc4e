"""The analysis computation shared by the form, the REST API and the CLI.

Converts the clinician's units to SI once, calls :mod:`hipmodel`, and builds the result
object of the stable JSON contract (keys ``force.*``, ``stress.*``, ``necrosis_stress``,
``classification``, ``model_version``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from app.core.formatting import fmt_against
from app.schemas.inputs import ForceInputs, HipInputs, NecrosisInput
from hipmodel import MODEL_VERSION, HipAnalysis, NecroticCap, analyse_force, analyse_hip
from hipmodel.force import GROUPS
from hipmodel.indices import DISCLAIMER, Classification
from hipmodel.muscles import MUSCLE_SETS
from hipmodel.stress import StressResult

__all__ = ["compute", "compute_force", "results_dict", "stress_dict", "invalid_stress_dict",
           "classification_dict"]

_MM = 1e-3
_GROUP_NAMES = {"a": "anterior", "b": "middle", "g": "posterior"}


def _f(v: Any) -> float:
    return float(np.asarray(v))


def _cap(n: NecrosisInput | None) -> NecroticCap | None:
    if n is None:
        return None
    return NecroticCap(math.radians(n.theta_deg), math.radians(n.phi_deg),
                       math.radians(n.size_deg))


_STRESS_KEYS = ("pole_theta_deg", "pole_phi_deg", "theta_a_deg", "p0_bw", "pmax_bw",
                "gradient_index_bw", "functional_angle_deg", "pole_in_weight_bearing_area",
                "pole_vector")


def invalid_stress_dict(reason: str, message: str, weight_n: float | None) -> dict[str, Any]:
    """Stress block of a hip the contact-stress model cannot describe: every value null
    (never a number), ``valid`` false, the reason code and the plain-words message."""
    out: dict[str, Any] = dict.fromkeys(_STRESS_KEYS)
    if weight_n is not None:
        out.update(dict.fromkeys(("p0_mpa", "pmax_mpa", "gradient_index_mpa_per_m")))
    out.update({"valid": False, "reason": reason, "message": message})
    return out


def stress_dict(s: StressResult, radius_m: float, weight_n: float | None) -> dict[str, Any]:
    """Stress block of the contract: normalised (m⁻², m⁻³) and, with a weight, MPa."""
    out: dict[str, Any] = {
        "pole_theta_deg": math.degrees(_f(s.pole_theta)),
        "pole_phi_deg": math.degrees(_f(s.pole_phi)),
        "theta_a_deg": math.degrees(_f(s.theta_a)),
        "p0_bw": _f(s.p0),
        "pmax_bw": _f(s.p_max),
        "gradient_index_bw": _f(s.gradient_index),
        "functional_angle_deg": math.degrees(_f(s.functional_angle)),
        "pole_in_weight_bearing_area": bool(s.pole_in_weight_bearing_area),
        "pole_vector": [float(c) for c in np.asarray(s.pole)],
    }
    if weight_n is not None:
        out["p0_mpa"] = out["p0_bw"] * weight_n / 1e6
        out["pmax_mpa"] = out["pmax_bw"] * weight_n / 1e6
        out["gradient_index_mpa_per_m"] = out["gradient_index_bw"] * weight_n / 1e6
    return out


def classification_dict(c: Classification) -> dict[str, Any]:
    """Reading block of the contract: overall, basis, completeness and every criterion
    with its threshold, the reason for it and its source."""
    return {
        "overall": c.overall,
        "basis": c.basis,
        "complete": c.complete,
        "evaluated_overall": c.evaluated_overall,
        "criteria": [
            {"name": k.name, "value": k.value, "unit": k.unit, "category": k.category,
             "evaluated": k.evaluated, "flags": k.flags, "threshold": k.threshold,
             "ratio": k.ratio, "against": fmt_against(k.name, k.symbol, k.unit, k.value,
                                                      k.threshold) or None,
             "normal_range": k.normal_range, "basis": k.basis,
             "rule": k.rule, "explanation": k.explanation, "reason": k.reason}
            for k in c.criteria
        ],
        "flags": c.flags,
        "headline": c.headline,
        "note": DISCLAIMER,
    }


def results_dict(a: HipAnalysis) -> dict[str, Any]:
    """Result object of the JSON contract for one analysed hip."""
    R = np.asarray(a.R, dtype=float)
    force: dict[str, Any] = {
        "R_bw": float(np.linalg.norm(R)),
        "theta_R_deg": math.degrees(a.theta_R),
        "R_components_bw": [float(c) for c in R],
        "source": "reduction_model" if a.force is not None else "given",
    }
    if a.force is not None:
        force["group_tensions_bw_per_m2"] = {
            _GROUP_NAMES[g]: _f(a.force.tensions[i]) for i, g in enumerate(GROUPS)
        }
        force["muscle_forces_bw"] = {
            name: _f(a.force.muscle_forces[i])
            for i, name in enumerate(MUSCLE_SETS["9"].names)
        }
    nec: dict[str, Any] | None = None
    if a.necrosis is not None:
        if a.necrosis.valid and a.necrosis.stress is not None:
            nec = {"valid": True, "pole_in_cap": a.necrosis.pole_in_cap}
            nec.update(stress_dict(a.necrosis.stress, a.radius, a.body_weight))
        else:
            nec = {"valid": False, "reason": a.necrosis.reason, "message": a.necrosis.message}
    if a.stress_message is None:
        stress = stress_dict(a.stress, a.radius, a.body_weight)
    else:
        stress = invalid_stress_dict(str(np.ravel(a.stress.reason)[0]), a.stress_message,
                                     a.body_weight)
    return {
        "force": force,
        "stress": stress,
        "necrosis_stress": nec,
        "classification": classification_dict(a.classification),
        "classification_intact": (None if a.classification_intact is None
                                  else classification_dict(a.classification_intact)),
        "body_weight_n": a.body_weight,
        "model_version": MODEL_VERSION,
    }


def analyse(inputs: HipInputs) -> HipAnalysis:
    """Run the models for validated radiograph inputs (raises ModelDomainError without a
    force; a hip beyond the stress model gets an incomplete reading)."""
    return analyse_hip(
        inputs.l_mm * _MM, inputs.c_mm * _MM, inputs.h_mm * _MM, inputs.z_mm * _MM,
        inputs.x_mm * _MM, inputs.r_mm * _MM, math.radians(inputs.ce_deg),
        body_mass=inputs.weight_kg, cap=_cap(inputs.necrosis), strict=False,
    )


def compute(inputs: HipInputs) -> dict[str, Any]:
    """Results of the JSON contract for radiograph inputs.

    Raises
    ------
    hipmodel.ModelDomainError
        When the hip lies outside the reduction model's validity (it has no force). A
        hip the contact-stress model cannot describe gets its force and an incomplete
        reading, its stress block null with the reason (:func:`invalid_stress_dict`).
    """
    return results_dict(analyse(inputs))


def compute_force(inputs: ForceInputs) -> dict[str, Any]:
    """Results of the JSON contract for a given force (stress model only)."""
    a = analyse_force(
        inputs.force_bw, math.radians(inputs.theta_r_deg), inputs.r_mm * _MM,
        math.radians(inputs.ce_deg), body_mass=inputs.weight_kg, cap=_cap(inputs.necrosis),
        strict=False,
    )
    return results_dict(a)
