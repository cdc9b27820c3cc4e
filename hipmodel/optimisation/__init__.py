"""Static optimisation muscle models of the hip in one-legged stance (9 and 27 muscles).

Every muscle force F_i is its own unknown, ``0 ≤ F_i ≤ σ_max A_i`` (σ_max = 1 MPa,
A_i the PCSA). The three moment equations of the pelvis and upper body constrain the
forces; a criterion from :data:`CRITERIA` picks one force pattern and the hip joint
resultant force follows from the force balance ``R = Σ F_i e_i + W`` (docs/optimisation.md).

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

Modules: :mod:`~hipmodel.optimisation.problem` (constants, geometry, equilibrium, result
types), :mod:`~hipmodel.optimisation.criteria` (registry and criterion values),
:mod:`~hipmodel.optimisation.lp` and :mod:`~hipmodel.optimisation.nonlinear` (solvers),
:mod:`~hipmodel.optimisation.solve` (entry points) and
:mod:`~hipmodel.optimisation.published` (the whole Tab. 5.1 and the comparison with it).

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

from hipmodel.optimisation.criteria import CRITERIA, Criterion, criterion_value, get_criterion
from hipmodel.optimisation.problem import (
    BODY_WEIGHT_N,
    MODELS,
    RESIDUAL_TOLERANCE,
    SIGMA_MAX_PA,
    EquilibriumProblem,
    OptimisationError,
    OptimisationResult,
    PatientGeometry,
    equilibrium_problem,
)
from hipmodel.optimisation.published import (
    PUBLISHED_TABLE_5_1,
    R_TOLERANCE_BW,
    REASONS,
    S_TOLERANCE,
    Comparison,
    compare_published,
)
from hipmodel.optimisation.solve import optimise, optimise_all

__all__ = [
    "BODY_WEIGHT_N",
    "CRITERIA",
    "MODELS",
    "PUBLISHED_TABLE_5_1",
    "REASONS",
    "R_TOLERANCE_BW",
    "S_TOLERANCE",
    "RESIDUAL_TOLERANCE",
    "SIGMA_MAX_PA",
    "Comparison",
    "Criterion",
    "EquilibriumProblem",
    "OptimisationError",
    "OptimisationResult",
    "PatientGeometry",
    "compare_published",
    "criterion_value",
    "equilibrium_problem",
    "get_criterion",
    "optimise",
    "optimise_all",
]
