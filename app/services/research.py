"""Research views of the static-optimisation muscle models (docs/optimisation.md).

:func:`muscle_study` solves every criterion of the registry on one muscle model for one
pelvis (the reference geometry of Daniel 2004 or a patient's radiograph parameters) —
the equivalent of Tab. 5.1 — and keeps the result: the same question is asked again
each time a researcher switches the criterion shown in detail.
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from hipmodel.optimisation import (
    CRITERIA,
    PUBLISHED_TABLE_5_1,
    SIGMA_MAX_PA,
    OptimisationError,
    OptimisationResult,
    PatientGeometry,
    equilibrium_problem,
    optimise,
)

__all__ = ["GEOMETRY_FIELDS", "CriterionRow", "MuscleStudy", "muscle_study", "activation_matrix",
           "result_json"]

#: Radiograph parameters that scale the muscle model, in the order of the form [mm].
GEOMETRY_FIELDS = ("l_mm", "c_mm", "h_mm", "z_mm", "x_mm")


@dataclass(frozen=True)
class CriterionRow:
    """One criterion of a study: its result, or why there is none.

    Attributes
    ----------
    criterion : str
        Criterion id.
    label, formula : str
        As in the registry.
    result : OptimisationResult or None
        None when the solve failed (``error`` says why).
    error : str or None
        Message of the :class:`~hipmodel.optimisation.OptimisationError`.
    published : tuple or None
        Daniel (2004), Tab. 5.1: R/W_B (x, y, z), |R|/W_B, S — where the specification
        quotes the row and the geometry is the reference one.
    """

    criterion: str
    label: str
    formula: str
    result: OptimisationResult | None
    error: str | None
    published: tuple[float, float, float, float, float] | None

    @property
    def activations(self) -> list[float] | None:
        """σ_i/σ_max per muscle [1] (None without a result)."""
        if self.result is None:
            return None
        return [float(s) / SIGMA_MAX_PA for s in self.result.stresses]


@dataclass(frozen=True)
class MuscleStudy:
    """Every criterion on one muscle model for one pelvis.

    Attributes
    ----------
    model : str
        ``"9"`` or ``"27"``.
    geometry_mm : dict or None
        l, C, H, z, x [mm]; None for the reference geometry.
    muscle_names : tuple of str
    rows : list of CriterionRow
        Registry order.
    total_time_s : float
        Wall-clock time of all solves [s].
    """

    model: str
    geometry_mm: dict[str, float] | None
    muscle_names: tuple[str, ...]
    rows: list[CriterionRow]
    total_time_s: float


_cache: OrderedDict[tuple[object, ...], MuscleStudy] = OrderedDict()
_cache_lock = threading.Lock()
_CACHE_SIZE = 32


def muscle_study(model: str, geometry_mm: dict[str, float] | None = None) -> MuscleStudy:
    """Solve every criterion of ``model`` for the reference pelvis or ``geometry_mm``.

    Parameters
    ----------
    model : str
        ``"9"`` or ``"27"``.
    geometry_mm : dict, optional
        ``l_mm, c_mm, h_mm, z_mm, x_mm`` [mm] (range-checked: raises
        :class:`~hipmodel.validation.InputRangeError`).

    Returns
    -------
    MuscleStudy
        Cached per (model, geometry); a criterion whose solve fails has ``error`` set
        instead of a result.
    """
    key = (model, tuple(sorted(geometry_mm.items())) if geometry_mm else None)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            return hit
    geometry = None
    if geometry_mm is not None:
        geometry = PatientGeometry(*(geometry_mm[f] * 1e-3 for f in GEOMETRY_FIELDS))
    problem = equilibrium_problem(model, geometry=geometry)
    rows = []
    total = 0.0
    for cid, crit in CRITERIA.items():
        result, error = None, None
        try:
            result = optimise(problem, cid)
            total += result.solve_time
        except OptimisationError as exc:
            error = str(exc)
        published = PUBLISHED_TABLE_5_1.get((model, cid)) if geometry is None else None
        rows.append(CriterionRow(cid, crit.label, crit.formula, result, error, published))
    study = MuscleStudy(model, dict(geometry_mm) if geometry_mm else None,
                        problem.muscles.names, rows, total)
    with _cache_lock:
        _cache[key] = study
        while len(_cache) > _CACHE_SIZE:
            _cache.popitem(last=False)
    return study


def activation_matrix(study: MuscleStudy) -> np.ndarray:
    """σ_i/σ_max, criteria × muscles (NaN for failed solves) [1]."""
    out = np.full((len(study.rows), len(study.muscle_names)), np.nan)
    for i, row in enumerate(study.rows):
        act = row.activations
        if act is not None:
            out[i] = act
    return out


def result_json(result: OptimisationResult, *, reference: bool = False) -> dict[str, Any]:
    """JSON-ready dictionary of one optimisation result.

    Parameters
    ----------
    result : OptimisationResult
        The result.
    reference : bool, optional
        True when the result is on the reference geometry of the published scripts: then
        the published row of Tab. 5.1 is added beside ours (key ``published``).
    """
    out = {
        "model": result.model,
        "criterion": result.criterion,
        "R_components_bw": [float(v) for v in result.R_bw],
        "R_bw": result.R_bw_magnitude,
        "theta_R_deg": math.degrees(result.theta_R),
        "synergism_index": result.synergism_index,
        "muscle_forces_N": result.muscle_forces(),
        "muscle_stresses_MPa": {n: float(s) * 1e-6 for n, s in
                                zip(result.muscle_names, result.stresses, strict=True)},
        "residual": result.residual,
        "objective": result.objective,
        "method": result.method,
        "global_optimum": result.global_optimum,
        "solve_time_s": result.solve_time,
        "status": result.status,
        "body_weight_n": result.body_weight,
    }
    if reference:
        out["published"] = _published_json(result)
    return out


def _published_json(result: OptimisationResult) -> dict[str, Any] | None:
    from hipmodel.optimisation import R_TOLERANCE_BW, S_TOLERANCE, compare_published

    cmp = compare_published(result)
    if cmp is None:
        return None
    return {
        "source": "Daniel 2004, Tab. 5.1",
        "R_components_bw": list(cmp.published[:3]),
        "R_bw": cmp.published[3],
        "synergism_index": cmp.published[4],
        "reproduced": cmp.reproduced,
        "S_reproduced": cmp.s_reproduced,
        "tolerance_R_bw": R_TOLERANCE_BW,
        "tolerance_S": S_TOLERANCE,
        "reason": cmp.reason,
    }
