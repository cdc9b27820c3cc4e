"""The optimisation criteria of Daniel 2004, Tab. 5.1: registry and their values as
functions of the muscle forces (docs/optimisation.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hipmodel.optimisation.problem import GTO_PARAMETERS, EquilibriumProblem, FloatArray


@dataclass(frozen=True)
class Criterion:
    """One optimisation criterion of the registry.

    Attributes
    ----------
    id : str
        Identifier used by the API and the CLI (``"sigma2"``).
    label : str
        Name as in the published table (``"sigma^2"``).
    formula : str
        What is minimised (or, with ``sense == "max"``, maximised).
    kind : str
        ``"linear"`` (solved as a linear programme) or ``"nonlinear"``.
    sense : str
        ``"min"`` or ``"max"``.
    """

    id: str
    label: str
    formula: str
    kind: str
    sense: str = "min"


def _registry() -> dict[str, Criterion]:
    out: list[Criterion] = []
    for n in range(1, 8):
        out.append(Criterion(f"F{n}", f"F^{n}", f"Σ F_i^{n}", "linear" if n == 1 else "nonlinear"))
    for n in range(1, 8):
        out.append(Criterion(f"sigma{n}", f"sigma^{n}", f"Σ (F_i/A_i)^{n}",
                             "linear" if n == 1 else "nonlinear"))
    out += [
        Criterion("F_Fmax1", "F/Fmax", "Σ F_i/F_max,i", "linear"),
        Criterion("F_Fmax2", "(F/Fmax)^2", "Σ (F_i/F_max,i)^2", "nonlinear"),
        Criterion("F_Mmax1", "F/Mmax", "Σ F_i/|M_max,i|, M_max,i = F_max,i (r_i × e_i)",
                  "linear"),
        Criterion("F_Mmax2", "(F/Mmax)^2", "Σ (F_i/|M_max,i|)^2", "nonlinear"),
        Criterion("My_F_Mmax1", "My(F/Mmax)",
                  "Σ s_i F_i/|M_max,i,y|, s_i = sign(M_max,i,y · M_req,y)", "linear"),
        Criterion("My_F_Mmax2", "My(F/Mmax)^2",
                  "Σ s_i (F_i/|M_max,i,y|)^2, s_i = sign(M_max,i,y · M_req,y)", "nonlinear"),
        Criterion("R_lin", "Rlin", "|R_x| + |R_y| + |R_z|", "linear"),
        Criterion("R_nonlin", "Rnonlin", "|R|", "nonlinear"),
        Criterion("double_lp", "double-LP",
                  "min max_i σ_i, then min Σ F_i with σ_i ≤ that maximum", "linear"),
        Criterion("soft_saturation", "soft-saturation", "Σ sqrt(1 − (σ_i/σ_max)^2)",
                  "nonlinear", "max"),
        Criterion("gto_lin", "GTO-lin", "Σ N_GTO,i F_i", "linear"),
        Criterion("gto_nonlin1", "GTO-nonlin1",
                  "Σ N_GTO,i a (b F_eff + 1 − exp(−F_eff/c)), "
                  "F_eff = max(0, F_i/N_GTO,i − F_th)", "nonlinear"),
        Criterion("gto_nonlin2", "GTO-nonlin2", "Σ N_GTO,i A ln(F_i/(N_GTO,i B) + 1)",
                  "nonlinear"),
    ]
    return {c.id: c for c in out}


#: The criteria of Daniel 2004, Tab. 5.1, by id (docs/optimisation.md).
CRITERIA: dict[str, Criterion] = _registry()


def get_criterion(criterion: str) -> Criterion:
    """Look up a criterion by id.

    Parameters
    ----------
    criterion : str
        An id of :data:`CRITERIA`, e.g. ``"F1"`` or ``"gto_nonlin2"``.

    Returns
    -------
    Criterion

    Raises
    ------
    KeyError
        For an unknown id; the message lists the valid ones.

    Examples
    --------
    >>> get_criterion("sigma2").formula
    'Σ (F_i/A_i)^2'
    """
    try:
        return CRITERIA[criterion]
    except KeyError:
        raise KeyError(
            f"unknown criterion {criterion!r}; valid: {', '.join(CRITERIA)}"
        ) from None



@dataclass(frozen=True)
class _Power:
    """Σ s_i (w_i F_i)^n."""

    weights: FloatArray
    signs: FloatArray
    power: int


def _power_terms(problem: EquilibriumProblem, criterion: str) -> _Power | None:
    ms = problem.muscles
    ones = np.ones(problem.n)
    for prefix, weights in (
        ("F_Fmax", 1.0 / ms.f_max),
        ("F_Mmax", 1.0 / (ms.f_max * np.linalg.norm(problem.moment_arms, axis=1))),
        ("My_F_Mmax", 1.0 / (ms.f_max * np.abs(problem.moment_arms[:, 1]))),
        ("sigma", 1.0 / ms.pcsa),
        ("F", ones),
    ):
        tail = criterion.removeprefix(prefix)
        if tail != criterion and tail.isdigit():
            # s_i = +1 for a muscle whose M_y acts with the moment the equilibrium needs
            # (abductors in one-legged stance), −1 against it (adductors): the reading
            # under which the 9-muscle My criteria equal F/Mmax, as Daniel 2004 states
            # (§4.3), and which rewards adductor activation (docs/optimisation.md).
            signs = (np.sign(problem.moment_arms[:, 1] * problem.required_moment[1])
                     if prefix == "My_F_Mmax" else ones)
            return _Power(weights, signs, int(tail))
    if criterion == "gto_lin":
        return _Power(problem.gto_count, ones, 1)
    return None


def _gto1_rate(q: FloatArray) -> FloatArray:
    """Firing rate of one organ above threshold, a (b q + 1 − exp(−q/c)) [1/s]."""
    g = GTO_PARAMETERS
    return g["a"] * (g["b"] * q + 1.0 - np.exp(-q / g["c"]))


def criterion_value(criterion: str, problem: EquilibriumProblem, forces: FloatArray) -> float:
    """Value of a criterion for given muscle forces.

    Parameters
    ----------
    criterion : str
        Criterion id of :data:`CRITERIA`.
    problem : EquilibriumProblem
        The equilibrium the forces belong to.
    forces : array_like, shape (n,)
        Muscle forces [N].

    Returns
    -------
    float
        The criterion in its SI units (N^n for ``Fn``, Pa^n for ``sigman``, 1/s for the
        firing-rate criteria, N for ``R_lin``, ``R_nonlin`` and ``double_lp``'s Σ F_i,
        dimensionless otherwise).

    Examples
    --------
    >>> from hipmodel.optimisation import equilibrium_problem
    >>> p = equilibrium_problem("9")
    >>> criterion_value("F1", p, np.full(9, 100.0))
    900.0
    """
    get_criterion(criterion)
    return float(_values(criterion, problem, np.asarray(forces, dtype=float)))


def _values(criterion: str, problem: EquilibriumProblem, F: FloatArray) -> FloatArray:
    """Criterion values of force patterns F (..., n), summed over the last axis."""
    power = _power_terms(problem, criterion)
    if power is not None:
        return np.asarray(np.sum(power.signs * (power.weights * F) ** power.power, axis=-1))
    R = F @ problem.directions + problem.weight
    if criterion == "R_lin":
        return np.asarray(np.abs(R).sum(axis=-1))
    if criterion == "R_nonlin":
        return np.asarray(np.linalg.norm(R, axis=-1))
    if criterion == "double_lp":
        return np.asarray(F.sum(axis=-1))
    u = np.clip(F / problem.upper, 0.0, 1.0)
    if criterion == "soft_saturation":
        return np.asarray(np.sum(np.sqrt(1.0 - u**2), axis=-1))
    N = problem.gto_count
    g = GTO_PARAMETERS
    if criterion == "gto_nonlin1":
        q = np.maximum(0.0, F / N - g["F_th"])
        return np.asarray(np.sum(N * _gto1_rate(q), axis=-1))
    # gto_nonlin2
    return np.asarray(np.sum(N * g["A"] * np.log(np.maximum(F, 0.0) / (N * g["B"]) + 1.0),
                             axis=-1))
