"""Scaled problem and the linear-programme solvers (HiGHS through scipy).

Unknowns are activations u_i = F_i / (σ_max A_i) ∈ [0, 1]; the moment rows are divided
by |a × W| so that every constraint and variable is of order one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog

from hipmodel.optimisation.criteria import _power_terms
from hipmodel.optimisation.problem import (
    RESIDUAL_TOLERANCE,
    EquilibriumProblem,
    FloatArray,
    OptimisationError,
)


@dataclass
class _Scaled:
    problem: EquilibriumProblem
    A: FloatArray  # (3, n) scaled moment per unit activation
    b: FloatArray  # (3,)
    scale: float  # [N·m]
    starts: list[FloatArray] = field(default_factory=list)


def _scaled(problem: EquilibriumProblem) -> _Scaled:
    scale = float(np.linalg.norm(problem.required_moment)) or 1.0
    A = (problem.moment_arms * problem.upper[:, None]).T / scale
    return _Scaled(problem, A, problem.required_moment / scale, scale)


class _SolveFailure(Exception):
    pass


def _lp(
    s: _Scaled,
    cost: FloatArray,
    *,
    A_ub: FloatArray | None = None,
    b_ub: FloatArray | None = None,
    n_extra: int = 0,
    extra_bounds: Sequence[tuple[float, float | None]] = (),
    upper: FloatArray | None = None,
) -> FloatArray:
    """One LP in activations (plus ``n_extra`` auxiliary variables at the end)."""
    n = s.problem.n
    hi = np.ones(n) if upper is None else upper
    bounds = [(0.0, float(h)) for h in hi] + list(extra_bounds)
    aeq = s.A
    if n_extra:
        aeq = np.hstack([aeq, np.zeros((3, n_extra))])
    c = np.asarray(cost, dtype=float)
    cmax = float(np.max(np.abs(c))) or 1.0
    res = linprog(c / cmax, A_ub=A_ub, b_ub=b_ub, A_eq=aeq, b_eq=s.b, bounds=bounds,
                  method="highs")
    if res.status == 2:
        raise OptimisationError("infeasible", "the muscles cannot balance the pelvis within "
                                "their force bounds (the linear programme is infeasible)")
    if res.status != 0:
        raise _SolveFailure(f"HiGHS status {res.status}: {res.message}")
    return np.asarray(res.x, dtype=float)


def _polish(s: _Scaled, u: FloatArray) -> FloatArray:
    """Move u onto A u = b with a minimum-norm step in the variables off their bounds."""
    u = np.clip(u, 0.0, 1.0)
    for _ in range(3):
        r = s.b - s.A @ u
        if np.max(np.abs(r)) * s.scale < 1e-3 * RESIDUAL_TOLERANCE:
            break
        free = (u > 1e-12) & (u < 1.0 - 1e-12)
        if np.linalg.matrix_rank(s.A[:, free]) < 3:
            free = np.ones_like(free)
        step = np.linalg.lstsq(s.A[:, free], r, rcond=None)[0]
        u = u.copy()
        u[free] = np.clip(u[free] + step, 0.0, 1.0)
    return u


def _snap(s: _Scaled, u: FloatArray) -> FloatArray:
    """Put activations within 1e-9 of a bound onto it (interior-point results approach
    their bounds only asymptotically), then restore the equilibrium."""
    u = np.where(u < 1e-9, 0.0, np.where(u > 1.0 - 1e-9, 1.0, u))
    return _polish(s, u)


def _linear_solution(s: _Scaled, criterion: str) -> tuple[FloatArray, str]:
    p = s.problem
    n = p.n
    if criterion == "R_lin":
        # |R_k| ≤ t_k: ±(D u + W) − t ≤ 0, rows scaled by W_B.
        D = (p.directions * p.upper[:, None]).T / p.body_weight
        w = p.weight / p.body_weight
        A_ub = np.block([[D, -np.eye(3)], [-D, -np.eye(3)]])
        b_ub = np.concatenate([-w, w])
        x = _lp(s, np.r_[np.zeros(n), np.ones(3)], A_ub=A_ub, b_ub=b_ub, n_extra=3,
                extra_bounds=[(0.0, None)] * 3)
        return x[:n], "highs (auxiliary variables)"
    if criterion == "double_lp":
        # Stage 1: minimise t with u_i ≤ t (σ_i = σ_max u_i, so max σ = σ_max t).
        A_ub = np.hstack([np.eye(n), -np.ones((n, 1))])
        x = _lp(s, np.r_[np.zeros(n), 1.0], A_ub=A_ub, b_ub=np.zeros(n), n_extra=1,
                extra_bounds=[(0.0, 1.0)])
        t = min(1.0, float(x[n]) * (1.0 + 1e-9) + 1e-12)
        u = _lp(s, p.upper, upper=np.full(n, t))
        return u, "highs (two LPs)"
    power = _power_terms(p, criterion)
    assert power is not None and power.power == 1
    return _lp(s, power.signs * power.weights * p.upper), "highs"
