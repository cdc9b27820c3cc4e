"""Static optimisation muscle models of the hip in one-legged stance (9 and 27 muscles).

Every muscle force F_i is its own unknown, ``0 ≤ F_i ≤ σ_max A_i`` (σ_max = 1 MPa,
A_i the PCSA). The three moment equations of the pelvis and upper body constrain the
forces; a criterion from :data:`CRITERIA` picks one force pattern and the hip joint
resultant force follows from the force balance ``R = Σ F_i e_i + W`` (hip-models.md §6).

Solvers, chosen by the shape of the criterion:

* linear criteria: one linear programme (HiGHS through :func:`scipy.optimize.linprog`);
  ``R_lin`` with three auxiliary variables, ``double_lp`` as two programmes;
* convex criteria (``F2``…``F7``, ``sigma2``…``sigma7``, ``F_Fmax2``, ``F_Mmax2``,
  ``R_nonlin``, ``soft_saturation``): a primal-dual interior-point method in
  activations ``u_i = F_i / (σ_max A_i)`` with analytic gradients and Hessians; its
  KKT point is the global optimum. Should it fail, SLSQP from two starts takes over;
* concave criteria (``gto_nonlin1``, ``gto_nonlin2``, ``My_F_Mmax2`` on the 9 muscles):
  the minimum lies on a vertex of the feasible polytope. Successive linear programming
  (each LP of the linearised criterion cannot increase a concave criterion) from eight
  vertices and, when the model is small enough (9 muscles), an exhaustive enumeration
  of every vertex, which proves the global optimum;
* indefinite criteria (``My_F_Mmax2`` on the 27 muscles, convex and concave terms
  mixed): SLSQP from eight starts, keeping the best feasible result.

``gto_nonlin1`` has a kink at the firing threshold; it is solved in the exact smooth
reformulation F_i = p_i + q_i, 0 ≤ p_i ≤ N_i F_th free of cost, q_i ≥ 0 above it.

Every result is polished onto the equality constraints and checked: moment residual
below :data:`RESIDUAL_TOLERANCE` [N·m], forces within their bounds, solver status. A
failed solve raises :class:`OptimisationError`, never returns a number.

References
----------
.. [1] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, ch. 5 (27-muscle model, optimisation criteria, Tab. 5.1).
.. [2] Crowninshield RD, Brand RA (1981). A physiologically based criterion of muscle
   force prediction in locomotion. J Biomech 14:793-801.
   doi:10.1016/0021-9290(81)90035-X
.. [3] Iglič A, Srakar F, Antolič V (1993). Influence of the pelvic shape on the
   biomechanical status of the hip. Clin Biomech 8:223-224.
   doi:10.1016/0268-0033(93)90019-E
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import Bounds, linprog, minimize

from hipmodel.force import LEG_WEIGHT_FRACTION
from hipmodel.geometry import rot_y
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M, MuscleSet, get_muscle_set
from hipmodel.validation import ModelDomainError, check_range

__all__ = [
    "BODY_WEIGHT_N",
    "CRITERIA",
    "MODELS",
    "PUBLISHED_TABLE_5_1",
    "RESIDUAL_TOLERANCE",
    "SIGMA_MAX_PA",
    "Criterion",
    "EquilibriumProblem",
    "OptimisationError",
    "OptimisationResult",
    "PatientGeometry",
    "criterion_value",
    "equilibrium_problem",
    "get_criterion",
    "optimise",
    "optimise_all",
]

FloatArray = NDArray[np.float64]

#: Muscle models available for optimisation.
MODELS = ("9", "27")
#: Maximal muscle stress σ_max bounding every force, F_i ≤ σ_max A_i [Pa].
SIGMA_MAX_PA = 1.0e6
#: Rows of Daniel (2004), Tab. 5.1 quoted in hip-models.md §9, by (model, criterion):
#: R/W_B components (x, y, z) and magnitude [1], synergism index S [1].
PUBLISHED_TABLE_5_1: dict[tuple[str, str], tuple[float, float, float, float, float]] = {
    ("9", "F1"): (2.24, 0.12, -0.27, 2.26, 0.77),
    ("9", "sigma2"): (2.35, 0.09, -0.34, 2.38, 3.71),
    ("27", "F1"): (2.49, 0.24, -0.28, 2.51, 0.89),
}

#: Body weight of the published scripts W_B [N].
BODY_WEIGHT_N = 800.0
#: Horizontal distance from the loaded hip to the centre of gravity, c = 0.505 l [1].
COG_FRACTION = 0.505
#: Horizontal distance from the hip to the loaded leg's centre of gravity, b = 0.24 l [1].
LEG_OFFSET_FRACTION = 0.24
#: Rotation of the pelvic points about y, ``r ← rot_y(r, −0.5°)`` [rad].
PELVIC_ROTATION_RAD = math.radians(-0.5)
#: Largest accepted moment residual |Σ r_i × F_i + a × W| [N·m].
RESIDUAL_TOLERANCE = 1e-6
#: Density of muscle tissue for the Golgi tendon organ count [kg/m³].
MUSCLE_DENSITY = 1040.0
#: Golgi tendon organs per muscle spindle [1].
GTO_PER_SPINDLE = 0.8
#: Parameters of the GTO firing-rate criteria (Daniel 2004): a [1/s], b [1/N], c [N],
#: threshold F_th [N], A [1/s], B [N].
GTO_PARAMETERS = {"a": 40.0, "b": 0.3524, "c": 0.857, "F_th": 0.17, "A": 60.0, "B": 4.0}

# Femoral points on the greater trochanter (scaled with the patient's x and z).
_TROCHANTERIC_LIMIT = 0.10
# Vertex enumeration is used when it needs at most this many candidate points.
_ENUMERATION_LIMIT = 200_000


class OptimisationError(ModelDomainError):
    """A muscle optimisation did not give a valid answer (solver failure, infeasible
    equilibrium, or a result failing the residual / bound checks).

    Attributes
    ----------
    reason : str
        ``"solver_failed"``, ``"infeasible"`` or ``"check_failed"``.
    criterion : str
        Criterion id.
    model : str
        Muscle model.
    """

    def __init__(self, reason: str, message: str, *, criterion: str = "", model: str = ""):
        super().__init__(reason, message)
        self.criterion = criterion
        self.model = model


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
        Criterion("My_F_Mmax1", "My(F/Mmax)", "Σ sign(M_max,i,y) F_i/|M_max,i,y|", "linear"),
        Criterion("My_F_Mmax2", "My(F/Mmax)^2", "Σ sign(M_max,i,y) (F_i/|M_max,i,y|)^2",
                  "nonlinear"),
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


#: The criteria of Daniel 2004, Tab. 5.1, by id (hip-models.md §6).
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
class PatientGeometry:
    """Radiograph parameters that scale the muscle attachment points (hip-models.md §2).

    Attributes
    ----------
    interhip_distance : float
        Interhip distance l [m].
    pelvic_width : float
        Pelvic width C [m].
    pelvic_height : float
        Pelvic height H [m].
    trochanter_z : float
        Horizontal coordinate z of the effective attachment point on the greater
        trochanter, positive lateral [m].
    trochanter_x : float
        Vertical coordinate x of that point, positive below the head centre [m].

    Raises
    ------
    InputRangeError
        If a value lies outside its physiological range.
    """

    interhip_distance: float
    pelvic_width: float
    pelvic_height: float
    trochanter_z: float
    trochanter_x: float

    def __post_init__(self) -> None:
        for name, value in zip(("l_mm", "c_mm", "h_mm", "z_mm", "x_mm"), self.values(),
                               strict=True):
            check_range(name, value)

    def values(self) -> tuple[float, float, float, float, float]:
        """(l, C, H, z, x) [m]."""
        return (self.interhip_distance, self.pelvic_width, self.pelvic_height,
                self.trochanter_z, self.trochanter_x)

    @classmethod
    def reference(cls) -> PatientGeometry:
        """The reference pelvis of the 9-muscle table (all scale ratios 1)."""
        ref = REFERENCE_PELVIS_M
        return cls(ref["l"], ref["C"], ref["H"], ref["z"], ref["x"])


@dataclass(frozen=True)
class EquilibriumProblem:
    """Geometry and loads of one optimisation problem.

    Attributes
    ----------
    model : str
        Muscle model (``"9"`` or ``"27"``).
    muscles : MuscleSet
        The muscle set (names, PCSA, F_max, spindle density).
    pelvic, femoral : ndarray, shape (n, 3)
        Scaled and rotated attachment points r_i, r'_i, model frame [m].
    directions : ndarray, shape (n, 3)
        Unit vectors e_i = (r'_i − r_i)/|r'_i − r_i| [1].
    moment_arms : ndarray, shape (n, 3)
        Moment per newton of muscle force, r_i × e_i [m].
    required_moment : ndarray, shape (3,)
        The muscles must supply Σ F_i (r_i × e_i) = −a × W [N·m].
    weight : ndarray, shape (3,)
        Body weight less the loaded leg, W = (W_B − W_L, 0, 0) [N].
    body_weight : float
        W_B [N].
    upper : ndarray, shape (n,)
        Upper bounds σ_max A_i [N].
    gto_count : ndarray, shape (n,)
        Golgi tendon organs N_GTO,i = 0.8 ρ_spindle,i m_i, m_i in grams [1].
    """

    model: str
    muscles: MuscleSet
    pelvic: FloatArray
    femoral: FloatArray
    directions: FloatArray
    moment_arms: FloatArray
    required_moment: FloatArray
    weight: FloatArray
    body_weight: float
    upper: FloatArray
    gto_count: FloatArray

    @property
    def n(self) -> int:
        """Number of muscles."""
        return self.muscles.n


def equilibrium_problem(
    model: str | int = "9",
    *,
    geometry: PatientGeometry | None = None,
    body_weight: float = BODY_WEIGHT_N,
    pelvic_rotation: float = PELVIC_ROTATION_RAD,
    cog_fraction: float = COG_FRACTION,
) -> EquilibriumProblem:
    """Set up the equilibrium of hip-models.md §6 for one muscle model.

    Parameters
    ----------
    model : str or int
        ``"9"`` or ``"27"``.
    geometry : PatientGeometry, optional
        Patient scaling. None (default) is the reference geometry of the published
        scripts (all scale ratios 1, l = 16.9 cm).
    body_weight : float, optional
        W_B [N], default 800 N.
    pelvic_rotation : float, optional
        Rotation φ of the pelvic points, ``r ← rot_y(r, φ)`` [rad]; default −0.5° as in
        the published scripts (for sensitivity studies).
    cog_fraction : float, optional
        Distance c of the centre of gravity from the loaded hip as a fraction of l [1];
        default 0.505 as in the published scripts (0.5 in the reduction model).

    Returns
    -------
    EquilibriumProblem

    Notes
    -----
    With a patient geometry the pelvic points are scaled ``r_x *= H/H_ref``,
    ``r_z *= C/C_ref`` and the femoral points on the greater trochanter (those with
    ``|r'_x| < 10 cm``) ``r'_x *= x/x_ref``, ``r'_z *= z/z_ref``, as in §2 step 1; for
    the 27-muscle model the same rule applies to its own points, so the lesser
    trochanter insertions (iliacus, psoas, pectineus) and the short external rotators
    follow the greater trochanter. Then, for every geometry: the femoral points are
    rotated by −arcsin(b/x0), b = 0.24 l, x0 = 42.3 cm; the pelvic points by −0.5°;
    ``W = (W_B − W_L, 0, 0)`` with W_L = 0.16 W_B acts at z = a,
    ``a = (W_B c − W_L b)/(W_B − W_L)``, c = 0.505 l.

    Examples
    --------
    >>> p = equilibrium_problem("9")
    >>> p.n, round(float(p.required_moment[1]), 2)
    (9, -63.08)
    """
    if not (np.isfinite(body_weight) and body_weight > 0):
        raise ValueError(f"body_weight must be a positive force [N], {body_weight} was given")
    muscles = get_muscle_set(model)
    geo = geometry or PatientGeometry.reference()
    ref = REFERENCE_PELVIS_M
    length_l, width_c, height_h, troch_z, troch_x = geo.values()
    pelvic = muscles.pelvic.copy()
    femoral = muscles.femoral.copy()
    if geometry is not None:
        pelvic[:, 0] *= height_h / ref["H"]
        pelvic[:, 2] *= width_c / ref["C"]
        troch = np.abs(femoral[:, 0]) < _TROCHANTERIC_LIMIT
        femoral[troch, 0] *= troch_x / ref["x"]
        femoral[troch, 2] *= troch_z / ref["z"]
    b = LEG_OFFSET_FRACTION * length_l
    c = cog_fraction * length_l
    femoral = rot_y(femoral, -np.arcsin(b / FEMUR_LENGTH_M))
    pelvic = rot_y(pelvic, pelvic_rotation)
    d = femoral - pelvic
    length = np.linalg.norm(d, axis=1)
    e = d / length[:, None]
    w_leg = LEG_WEIGHT_FRACTION * body_weight
    weight = np.array([body_weight - w_leg, 0.0, 0.0])
    a = (body_weight * c - w_leg * b) / (body_weight - w_leg)
    required = -np.cross(np.array([0.0, 0.0, a]), weight)
    # Muscle mass m = ρ l0 A in grams; rest length l0 = |r − r'| of the scaled points.
    mass_g = MUSCLE_DENSITY * length * muscles.pcsa * 1e3
    arms = np.cross(pelvic, e)
    upper = SIGMA_MAX_PA * muscles.pcsa
    gto = GTO_PER_SPINDLE * muscles.spindle_density * mass_g
    for arr in (pelvic, femoral, e, arms, required, weight, upper, gto):
        arr.setflags(write=False)
    return EquilibriumProblem(
        model=muscles.name, muscles=muscles, pelvic=pelvic, femoral=femoral, directions=e,
        moment_arms=arms, required_moment=required, weight=weight,
        body_weight=float(body_weight), upper=upper, gto_count=gto)


@dataclass(frozen=True)
class OptimisationResult:
    """Muscle forces and hip joint force predicted by one criterion.

    Attributes
    ----------
    model : str
        Muscle model (``"9"`` or ``"27"``).
    criterion : str
        Criterion id.
    muscle_names : tuple of str
        Names, in the order of ``forces``.
    forces : ndarray, shape (n,)
        Muscle forces F_i [N].
    stresses : ndarray, shape (n,)
        Muscle stresses σ_i = F_i/A_i [Pa].
    R_bw : ndarray, shape (3,)
        Hip joint resultant force R/W_B in the model frame (x down, y posterior,
        z medial) [1].
    R_bw_magnitude : float
        |R|/W_B [1].
    theta_R : float
        Inclination of R from the vertical in the frontal plane, ``atan2(−R_z, R_x)``
        [rad].
    synergism_index : float
        S = Σ σ_i / max σ_j − 1 over all muscles [1] (0: one muscle, n − 1: all equal).
    objective : float
        Value of the criterion at the optimum, in the criterion's own SI units.
    residual : float
        Moment residual |Σ r_i × F_i + a × W| [N·m].
    solve_time : float
        Wall-clock time of the solve [s].
    status : str
        ``"optimal"``.
    method : str
        Solver path (``"highs"``, ``"slsqp"``, ``"slp+enumeration"`` ...).
    global_optimum : bool
        True when the result is the global optimum by construction (linear
        programme, convex criterion, or exhaustive vertex enumeration); False when it is
        the best of several local optima.
    n_starts : int
        Number of starting points tried (1 for a linear programme).
    body_weight : float
        W_B [N].
    """

    model: str
    criterion: str
    muscle_names: tuple[str, ...]
    forces: FloatArray
    stresses: FloatArray
    R_bw: FloatArray
    R_bw_magnitude: float
    theta_R: float
    synergism_index: float
    objective: float
    residual: float
    solve_time: float
    status: str
    method: str
    global_optimum: bool
    n_starts: int
    body_weight: float

    def muscle_forces(self) -> dict[str, float]:
        """Muscle forces by name [N]."""
        return {n: float(f) for n, f in zip(self.muscle_names, self.forces, strict=True)}


# --------------------------------------------------------------------------------------
# Criteria as functions of the forces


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
            signs = np.sign(problem.moment_arms[:, 1]) if prefix == "My_F_Mmax" else ones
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


# --------------------------------------------------------------------------------------
# Solvers. Unknowns are activations u_i = F_i / (σ_max A_i) ∈ [0, 1]; the moment rows are
# divided by |a × W| so that every constraint and variable is of order one.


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
        starts = _starts(s, n_starts or 8, seed)
        for u0 in starts:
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
    ``Σ F_i (r_i × e_i) + a × W = 0``; then ``R = Σ F_i e_i + W`` (hip-models.md §6).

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
