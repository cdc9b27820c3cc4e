"""Solvers of the nonlinear criteria: interior point (convex), successive linear
programming and vertex enumeration (concave), SLSQP multi-start (indefinite)."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import Bounds, linprog, minimize

from hipmodel.optimisation.criteria import (
    CRITERIA,
    _gto1_rate,
    _power_terms,
    _values,
    criterion_value,
)
from hipmodel.optimisation.lp import _lp, _polish, _Scaled, _snap, _SolveFailure
from hipmodel.optimisation.problem import (
    _ENUMERATION_LIMIT,
    GTO_PARAMETERS,
    RESIDUAL_TOLERANCE,
    EquilibriumProblem,
    FloatArray,
)

# Smooth criteria: fun(v) -> (value, gradient) in the solver variables v, a map v -> u and
# the equality matrix in v.


@dataclass
class _Smooth:
    fun: Callable[[FloatArray], tuple[float, FloatArray]]
    lo: FloatArray
    hi: FloatArray
    A: FloatArray
    to_u: Callable[[FloatArray], FloatArray]
    from_u: Callable[[FloatArray], FloatArray]
    shape: str  # "convex", "concave" or "indefinite"
    # Convex criteria: u -> (value, gradient, Hessian), the Hessian either its diagonal
    # (n,) for separable criteria or a full (n, n) matrix; used by the interior point.
    hess_fun: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]] | None = None


def _smooth(s: _Scaled, criterion: str) -> _Smooth:
    p = s.problem
    n = p.n
    U = p.upper
    zero, one = np.zeros(n), np.ones(n)
    ident: Callable[[FloatArray], FloatArray] = np.asarray
    power = _power_terms(p, criterion)
    if power is not None:
        k = power.power
        x_scale = power.weights * U  # term i is s_i (x_scale_i u_i)^k
        x_scale = x_scale / np.max(x_scale)
        sg = power.signs
        if np.all(sg > 0):
            def pnorm(u: FloatArray) -> tuple[float, FloatArray]:
                # Minimise (Σ x_i^k)^(1/k), same minimiser as Σ x_i^k, better conditioned.
                x = x_scale * np.maximum(u, 0.0)
                total = float(np.sum(x**k))
                if total <= 0.0:
                    return 0.0, x_scale.copy()
                f = total ** (1.0 / k)
                return f, f ** (1 - k) * x ** (k - 1) * x_scale

            ck = x_scale**k

            def power_sum(u: FloatArray) -> tuple[float, FloatArray, FloatArray]:
                # Σ (x_i)^k / k with its (diagonal) Hessian, for the interior point.
                uu = np.maximum(u, 0.0)
                return (float(np.sum(ck * uu**k)) / k, ck * uu ** (k - 1),
                        (k - 1) * ck * uu ** (k - 2))
            return _Smooth(pnorm, zero, one, s.A, ident, ident, "convex", power_sum)

        def signed(u: FloatArray) -> tuple[float, FloatArray]:
            x = x_scale * np.maximum(u, 0.0)
            return float(np.sum(sg * x**k)), k * sg * x ** (k - 1) * x_scale
        shape = "concave" if np.all(sg < 0) else "indefinite"
        return _Smooth(signed, zero, one, s.A, ident, ident, shape)

    if criterion == "R_nonlin":
        D = (p.directions * U[:, None]).T / p.body_weight
        w = p.weight / p.body_weight

        def r2(u: FloatArray) -> tuple[float, FloatArray]:
            R = D @ u + w
            return float(R @ R), 2.0 * (D.T @ R)

        DtD = 2.0 * D.T @ D

        def r2_hess(u: FloatArray) -> tuple[float, FloatArray, FloatArray]:
            f, grad = r2(u)
            return f, grad, DtD
        return _Smooth(r2, zero, one, s.A, ident, ident, "convex", r2_hess)

    if criterion == "soft_saturation":
        cap = 1.0 - 1e-9  # the gradient is infinite at u = 1

        def soft(u: FloatArray) -> tuple[float, FloatArray]:
            uc = np.clip(u, 0.0, cap)
            root = np.sqrt(1.0 - uc**2)
            return -float(np.sum(root)) / n, uc / root / n

        def soft_hess(u: FloatArray) -> tuple[float, FloatArray, FloatArray]:
            # The barrier keeps u < 1, where everything is finite.
            uc = np.clip(u, 0.0, 1.0 - 1e-15)
            root = np.sqrt(1.0 - uc**2)
            return -float(np.sum(root)) / n, uc / root / n, root**-3 / n
        return _Smooth(soft, zero, np.full(n, cap), s.A, ident, ident, "convex", soft_hess)

    N = p.gto_count
    g = GTO_PARAMETERS
    if criterion == "gto_nonlin2":
        norm = float(np.sum(N)) * g["A"]

        def gto2(u: FloatArray) -> tuple[float, FloatArray]:
            F = U * np.maximum(u, 0.0)
            f = float(np.sum(N * g["A"] * np.log(F / (N * g["B"]) + 1.0)))
            return f / norm, g["A"] * N * U / (F + N * g["B"]) / norm
        return _Smooth(gto2, zero, one, s.A, ident, ident, "concave")

    if criterion == "gto_nonlin1":
        # Exact smooth reformulation of the kink at the threshold: F_i = p_i + q_i with
        # p_i ≤ T_i = N_i F_th (free of cost) and q_i ≥ 0 costing N_i h(q_i/N_i), h concave
        # and increasing, so the cheapest split of a given F is p = min(F, T).
        T = np.minimum(N * g["F_th"], U) / U  # threshold in activation
        norm = float(np.sum(N)) * g["a"]

        def gto1(v: FloatArray) -> tuple[float, FloatArray]:
            q = U * np.maximum(v[n:], 0.0) / N  # force per organ above threshold [N]
            f = float(np.sum(N * _gto1_rate(q))) / norm
            dq = g["a"] * (g["b"] + np.exp(-q / g["c"]) / g["c"]) * U / norm
            return f, np.r_[zero, dq]

        def to_u(v: FloatArray) -> FloatArray:
            return np.asarray(v[:n] + v[n:])

        def from_u(u: FloatArray) -> FloatArray:
            pp = np.minimum(u, T)
            return np.r_[pp, u - pp]
        return _Smooth(gto1, np.r_[zero, zero], np.r_[T, 1.0 - T], np.hstack([s.A, s.A]),
                       to_u, from_u, "concave")
    raise AssertionError(criterion)  # pragma: no cover - the registry is closed


def _starts(s: _Scaled, count: int, seed: int) -> list[FloatArray]:
    """Feasible starting activations: LP vertices of several linear criteria, the
    min-max activation pattern, and vertices of random linear costs."""
    if len(s.starts) >= count:
        return s.starts[:count]
    p = s.problem
    n = p.n
    if not s.starts:
        x = _lp(s, np.r_[np.zeros(n), 1.0], A_ub=np.hstack([np.eye(n), -np.ones((n, 1))]),
                b_ub=np.zeros(n), n_extra=1, extra_bounds=[(0.0, 1.0)])
        s.starts.append(x[:n])  # every muscle equally activated as far as possible
        s.starts.append(_lp(s, p.upper))  # F1
        s.starts.append(_lp(s, np.ones(n)))  # sigma1
        s.starts.append(_lp(s, p.gto_count * p.upper))  # gto_lin
    rng = np.random.default_rng(seed)
    while len(s.starts) < count:
        s.starts.append(_lp(s, rng.uniform(0.05, 1.0, n)))
    return s.starts[:count]


def _slsqp(sm: _Smooth, v0: FloatArray, b: FloatArray) -> FloatArray | None:
    def eq(v: FloatArray) -> FloatArray:
        return np.asarray(sm.A @ v - b)

    def eq_jac(v: FloatArray) -> FloatArray:
        return sm.A

    f0 = abs(sm.fun(v0)[0]) or 1.0

    def fun(v: FloatArray) -> tuple[float, FloatArray]:
        f, g = sm.fun(v)
        return f / f0, g / f0

    res = minimize(fun, np.clip(v0, sm.lo, sm.hi), jac=True, method="SLSQP",
                   bounds=Bounds(sm.lo, sm.hi),
                   constraints=[{"type": "eq", "fun": eq, "jac": eq_jac}],
                   options={"ftol": 1e-13, "maxiter": 1000})
    # Status 8 ("positive directional derivative for linesearch") means no further
    # descent at machine precision; the caller still checks feasibility.
    if res.status not in (0, 8) or not np.all(np.isfinite(res.x)):
        return None
    return np.asarray(res.x, dtype=float)


def _interior_point(s: _Scaled, sm: _Smooth, max_iter: int = 200) -> FloatArray | None:
    """Optimum of a smooth convex criterion by a primal-dual interior-point method.

    Solves min f(u) subject to A u = b, lo ≤ u ≤ hi (the perturbed KKT conditions
    ∇f + Aᵀλ − z_lo + z_hi = 0, A u = b, (u − lo) z_lo = μ, (hi − u) z_hi = μ) by
    Newton steps with a fraction-to-the-boundary rule, μ shrinking with the duality gap.
    Every iterate stays strictly inside the bounds, where the criteria are finite; for
    a convex criterion the point it converges to is the global optimum.
    """
    hf = sm.hess_fun
    assert hf is not None
    A, b, lo, hi = sm.A, s.b, sm.lo, sm.hi
    # Scale the criterion by its value at the minimum-norm solution of A u = b, a
    # pattern of activations of the size of the optimum (for high powers the value at
    # mid-range activations would be orders of magnitude larger).
    u_ls = np.asarray(np.linalg.lstsq(s.A, b, rcond=None)[0], dtype=np.float64)
    u_rep = np.clip(sm.from_u(u_ls), lo, hi)
    f0 = abs(hf(u_rep)[0]) or abs(hf(lo + 0.5 * (hi - lo))[0]) or 1.0
    u = lo + 0.5 * (hi - lo)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return _ipm_loop(hf, A, b, lo, hi, u, f0, max_iter)


def _ipm_loop(hf: Callable[[FloatArray], tuple[float, FloatArray, FloatArray]],
              A: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray, u: FloatArray,
              f0: float, max_iter: int) -> FloatArray | None:
    n = lo.size
    lam = np.zeros(3)
    zl = np.ones(n)
    zu = np.ones(n)
    mu = 0.1
    for _ in range(max_iter):
        _, grad, hess = hf(u)
        grad, hess = grad / f0, hess / f0
        dl, du = u - lo, hi - u
        r_dual = grad + A.T @ lam - zl + zu
        r_prim = b - A @ u
        gap = float(zl @ dl + zu @ du) / (2 * n)
        if (np.max(np.abs(r_prim)) < 1e-13 and np.max(np.abs(r_dual)) < 1e-10
                and gap < 1e-12):
            return u
        mu = min(mu, 0.1 * gap)
        sigma = zl / dl + zu / du
        rhs = -(grad + A.T @ lam - mu / dl + mu / du)
        H = np.diag(hess + sigma) if hess.ndim == 1 else hess + np.diag(sigma)
        K = np.block([[H, A.T], [A, np.zeros((3, 3))]])
        try:
            step = np.linalg.solve(K, np.r_[rhs, r_prim])
        except np.linalg.LinAlgError:
            return None
        d_u, d_lam = step[:n], step[n:]
        d_zl = mu / dl - zl - zl / dl * d_u
        d_zu = mu / du - zu + zu / du * d_u
        alpha = 1.0
        for x, dx in ((dl, d_u), (du, -d_u), (zl, d_zl), (zu, d_zu)):
            neg = dx < 0
            if np.any(neg):
                alpha = min(alpha, 0.995 * float(np.min(-x[neg] / dx[neg])))
        u = u + alpha * d_u
        lam = lam + alpha * d_lam
        zl = zl + alpha * d_zl
        zu = zu + alpha * d_zu
        if not (np.all(np.isfinite(u)) and np.all(np.isfinite(zl + zu))):
            return None
    return None


def _slp(s: _Scaled, sm: _Smooth, v: FloatArray, max_iter: int = 50) -> FloatArray:
    """Successive linear programming; for a concave criterion every step is a descent."""
    f = sm.fun(v)[0]
    for _ in range(max_iter):
        w = _lp_v(s, sm, sm.fun(v)[1])
        w = sm.from_u(sm.to_u(w))
        fw = sm.fun(w)[0]
        if not fw < f - 1e-12 * max(1.0, abs(f)):
            break
        v, f = w, fw
    return v


def _lp_v(s: _Scaled, sm: _Smooth, cost: FloatArray) -> FloatArray:
    """LP over the solver variables v of a reformulated criterion."""
    c = np.asarray(cost, dtype=float)
    cmax = float(np.max(np.abs(c))) or 1.0
    res = linprog(c / cmax, A_eq=sm.A, b_eq=s.b, bounds=np.column_stack([sm.lo, sm.hi]),
                  method="highs")
    if res.status != 0:
        raise _SolveFailure(f"HiGHS status {res.status}: {res.message}")
    return np.asarray(res.x, dtype=float)


def _basic_solutions(s: _Scaled, levels: FloatArray) -> FloatArray:
    """Every point with n − 3 activations on one of their breakpoint ``levels`` (n, k)
    and the other three solving A u = b within [0, 1]: a superset of the vertices of
    the feasible polytope cut at the breakpoints."""
    n = s.problem.n
    k = levels.shape[1]
    out = []
    # All k^(n−3) assignments of the non-basic variables.
    idx = np.array(list(itertools.product(range(k), repeat=n - 3)))
    for basis in itertools.combinations(range(n), 3):
        B = s.A[:, basis]
        if abs(np.linalg.det(B)) < 1e-12:
            continue
        Binv = np.linalg.inv(B)
        rest = [i for i in range(n) if i not in basis]
        vals = levels[rest][np.arange(n - 3), idx]  # (m, n−3)
        xb = (s.b[None, :] - vals @ s.A[:, rest].T) @ Binv.T
        ok = np.all((xb >= -1e-12) & (xb <= 1.0 + 1e-12), axis=1)
        if not np.any(ok):
            continue
        u = np.empty((int(ok.sum()), n))
        u[:, rest] = vals[ok]
        u[:, list(basis)] = np.clip(xb[ok], 0.0, 1.0)
        out.append(u)
    return np.vstack(out) if out else np.empty((0, n))


def _enumeration_levels(s: _Scaled, criterion: str) -> FloatArray | None:
    p = s.problem
    n = p.n
    if criterion == "gto_nonlin1":
        T = np.minimum(p.gto_count * GTO_PARAMETERS["F_th"], p.upper) / p.upper
        levels = np.column_stack([np.zeros(n), T, np.ones(n)])
    else:
        levels = np.column_stack([np.zeros(n), np.ones(n)])
    count = math.comb(n, 3) * levels.shape[1] ** (n - 3)
    return levels if count <= _ENUMERATION_LIMIT else None


def _forces_objective(s: _Scaled, criterion: str, u: FloatArray) -> float:
    value = criterion_value(criterion, s.problem, s.problem.upper * u)
    return -value if CRITERIA[criterion].sense == "max" else value


def _nonlinear_solution(
    s: _Scaled, criterion: str, n_starts: int | None, seed: int
) -> tuple[FloatArray, str, bool, int]:
    sm = _smooth(s, criterion)
    candidates: list[FloatArray] = []
    if sm.hess_fun is not None:
        u = _interior_point(s, sm)
        if u is not None:
            return _snap(s, u), "interior point", True, 1
    if sm.shape == "convex":
        starts = _starts(s, n_starts or 2, seed)
        for u0 in starts:
            v = _slsqp(sm, sm.from_u(u0), s.b)
            if v is not None:
                candidates.append(sm.to_u(v))
        method, proven = "slsqp", True
    elif sm.shape == "concave":
        starts = _starts(s, n_starts or 8, seed)
        for u0 in starts:
            candidates.append(sm.to_u(_slp(s, sm, sm.from_u(u0))))
        method, proven = "slp multi-start", False
        levels = _enumeration_levels(s, criterion)
        if levels is not None:
            pts = _basic_solutions(s, levels)
            if len(pts):
                sign = -1.0 if CRITERIA[criterion].sense == "max" else 1.0
                vals = sign * _values(criterion, s.problem, pts * s.problem.upper)
                candidates.append(pts[int(np.argmin(vals))])
                method, proven = "slp + vertex enumeration", True
    else:
        # A convex-concave procedure (majorant minimised by the interior point) was
        # tried here: it stops in clearly worse local optima than SLSQP.
        starts = list(_starts(s, n_starts or 8, seed))
        power = _power_terms(s.problem, criterion)
        if power is not None:
            # The vertex of the linear analogue (same signed weights, power 1): with
            # rewarded terms the optimum tends to saturate muscles, as that vertex does.
            starts.append(_lp(s, power.signs * power.weights * s.problem.upper))
        for u0 in starts:
            candidates.append(u0)  # feasible: the result is never worse than a start
            v = _slsqp(sm, sm.from_u(u0), s.b)
            if v is not None:
                candidates.append(sm.to_u(v))
        method, proven = "slsqp multi-start", False
    best: FloatArray | None = None
    best_f = math.inf
    for u in candidates:
        u = _polish(s, u)
        if _residual(s.problem, s.problem.upper * u) >= RESIDUAL_TOLERANCE:
            continue
        f = _forces_objective(s, criterion, u)
        if f < best_f:
            best, best_f = u, f
    if best is None:
        raise _SolveFailure(f"no feasible local optimum from {len(starts)} starting points")
    return best, method, proven, len(starts)


def _residual(problem: EquilibriumProblem, forces: FloatArray) -> float:
    return float(np.linalg.norm(forces @ problem.moment_arms - problem.required_moment))
