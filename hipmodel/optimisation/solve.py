"""Entry points: one criterion on one model, and every criterion on every model."""

from __future__ import annotations

import time
from collections.abc import Iterable

import numpy as np

from hipmodel.optimisation.criteria import CRITERIA, criterion_value, get_criterion
from hipmodel.optimisation.lp import _linear_solution, _polish, _scaled, _SolveFailure
from hipmodel.optimisation.nonlinear import _nonlinear_solution, _residual
from hipmodel.optimisation.problem import (
    BODY_WEIGHT_N,
    MODELS,
    RESIDUAL_TOLERANCE,
    EquilibriumProblem,
    FloatArray,
    OptimisationError,
    OptimisationResult,
    PatientGeometry,
    equilibrium_problem,
)


def optimise(
    model: str | int | EquilibriumProblem,
    criterion: str,
    *,
    geometry: PatientGeometry | None = None,
    body_weight: float = BODY_WEIGHT_N,
    n_starts: int | None = None,
    seed: int = 0,
) -> OptimisationResult:
    """Muscle forces and hip joint force of one model under one criterion.

    Parameters
    ----------
    model : str, int or EquilibriumProblem
        ``"9"``, ``"27"``, or a problem from :func:`equilibrium_problem` (then
        ``geometry`` and ``body_weight`` are ignored).
    criterion : str
        Criterion id of :data:`CRITERIA`.
    geometry : PatientGeometry, optional
        Patient scaling; default the reference geometry.
    body_weight : float, optional
        W_B [N], default 800 N.
    n_starts : int, optional
        Starting points for nonlinear criteria (default 2 for convex, 8 otherwise).
    seed : int, optional
        Seed of the random extra starting points.

    Returns
    -------
    OptimisationResult

    Raises
    ------
    KeyError
        For an unknown criterion or model.
    OptimisationError
        When the solver fails or the result does not pass the checks.

    Notes
    -----
    Minimises the criterion over ``0 ≤ F_i ≤ σ_max A_i`` subject to
    ``Σ F_i (r_i × e_i) + a × W = 0``; then ``R = Σ F_i e_i + W`` (docs/optimisation.md).

    Examples
    --------
    >>> res = optimise("9", "F1")
    >>> np.round(res.R_bw, 2).tolist(), round(res.synergism_index, 2)
    ([2.24, 0.12, -0.27], 0.77)
    """
    crit = get_criterion(criterion)
    t0 = time.perf_counter()
    problem = (model if isinstance(model, EquilibriumProblem)
               else equilibrium_problem(model, geometry=geometry, body_weight=body_weight))
    s = _scaled(problem)
    try:
        if crit.kind == "linear":
            u, method = _linear_solution(s, criterion)
            proven, starts = True, 1
        else:
            u, method, proven, starts = _nonlinear_solution(s, criterion, n_starts, seed)
    except _SolveFailure as exc:
        raise OptimisationError("solver_failed", f"criterion {criterion} on the "
                                f"{problem.model}-muscle model: {exc}",
                                criterion=criterion, model=problem.model) from None
    except OptimisationError as exc:
        exc.criterion, exc.model = criterion, problem.model
        raise
    u = _polish(s, u)
    return _result(problem, criterion, u, time.perf_counter() - t0, method, proven, starts)


def _result(problem: EquilibriumProblem, criterion: str, u: FloatArray, elapsed: float,
            method: str, proven: bool, starts: int) -> OptimisationResult:
    if not (np.all(np.isfinite(u)) and np.all(u >= 0.0) and np.all(u <= 1.0)):
        raise OptimisationError("check_failed", f"criterion {criterion}: forces outside "
                                "their bounds", criterion=criterion, model=problem.model)
    F = problem.upper * u
    residual = _residual(problem, F)
    if not residual < RESIDUAL_TOLERANCE:
        raise OptimisationError(
            "check_failed", f"criterion {criterion} on the {problem.model}-muscle model: "
            f"moment residual {residual:.3g} N·m exceeds {RESIDUAL_TOLERANCE:g} N·m",
            criterion=criterion, model=problem.model)
    R = (F @ problem.directions + problem.weight) / problem.body_weight
    stress = F / problem.muscles.pcsa
    smax = float(np.max(stress))
    synergism = float(np.sum(stress) / smax - 1.0) if smax > 0 else 0.0
    for arr in (F, stress, R):
        arr.setflags(write=False)
    return OptimisationResult(
        model=problem.model,
        criterion=criterion,
        muscle_names=problem.muscles.names,
        forces=F,
        stresses=stress,
        R_bw=R,
        R_bw_magnitude=float(np.linalg.norm(R)),
        theta_R=float(np.arctan2(-R[2], R[0])),
        synergism_index=synergism,
        objective=criterion_value(criterion, problem, F),
        residual=residual,
        solve_time=elapsed,
        status="optimal",
        method=method,
        global_optimum=proven,
        n_starts=starts,
        body_weight=problem.body_weight,
    )


def optimise_all(
    models: Iterable[str | int] = MODELS,
    criteria: Iterable[str] | None = None,
    *,
    geometry: PatientGeometry | None = None,
    body_weight: float = BODY_WEIGHT_N,
) -> list[OptimisationResult]:
    """Every criterion on every model (the equivalent of Daniel 2004, Tab. 5.1).

    Parameters
    ----------
    models : iterable of str or int, optional
        Muscle models, default both.
    criteria : iterable of str, optional
        Criterion ids, default all of :data:`CRITERIA` in registry order.
    geometry : PatientGeometry, optional
        Patient scaling; default the reference geometry.
    body_weight : float, optional
        W_B [N].

    Returns
    -------
    list of OptimisationResult
        Model-major order.
    """
    ids = list(CRITERIA) if criteria is None else [get_criterion(c).id for c in criteria]
    out = []
    for m in models:
        problem = equilibrium_problem(m, geometry=geometry, body_weight=body_weight)
        for c in ids:
            out.append(optimise(problem, c))
    return out
