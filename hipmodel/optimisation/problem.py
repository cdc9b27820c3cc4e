"""Equilibrium of the pelvis in one-legged stance for the muscle models: constants of
the published scripts, the patient geometry, the problem and the result types
(docs/optimisation.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from hipmodel.force import LEG_WEIGHT_FRACTION
from hipmodel.geometry import rot_y
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M, MuscleSet, get_muscle_set
from hipmodel.validation import ModelDomainError, check_range

FloatArray = NDArray[np.float64]

#: Muscle models available for optimisation.
MODELS = ("9", "27")
#: Maximal muscle stress σ_max bounding every force, F_i ≤ σ_max A_i [Pa].
SIGMA_MAX_PA = 1.0e6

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
class PatientGeometry:
    """Radiograph parameters that scale the muscle attachment points (docs/models.md §2).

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
    """Set up the equilibrium of docs/optimisation.md for one muscle model.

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
