"""Contact stress on the articular sphere: the cosine model.

The femoral head and the acetabulum are congruent spheres of radius r, the acetabulum a
hemisphere, the cartilage linear-elastic, so that ``p = p0 cos ν`` (ν the angle from
the stress pole P) wherever ``cos ν > 0`` on the acetabular hemisphere, and the stress
transmits the resultant force R (docs/models.md §3).

All functions take scalars or arrays. R may be given normalised to body weight, in
which case stresses come out as p/W_B [m⁻²]; in newtons it gives pascals.

References
----------
.. [1] Ipavec M, Brand RA, Pedersen DR, Mavčič B, Kralj-Iglič V, Iglič A (1999).
   Mathematical modelling of stress in the hip during gait. J Biomech 32:1229-1235.
   doi:10.1016/S0021-9290(99)00119-4
.. [2] Iglič A, Kralj-Iglič V (1999). Computer system for determination of hip joint
   contact stress distribution from standard AP pelvic radiograph. Radiol Oncol 33:263.
.. [3] Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation,
   CTU Prague, Eqs. 4.40-4.50 (acetabular frame).

The model is split by subject into submodules, all re-exported here (public API and the
private tables and helpers that the scalar and compiled paths share):

- :mod:`hipmodel.stress.pole`: the pole equation and its vectorised solvers.
- :mod:`hipmodel.stress.acetabular`: the stress in the acetabular frame.
- :mod:`hipmodel.stress.contact`: :class:`StressResult` of a force in the model frame,
  of any direction or in the frontal plane.
- :mod:`hipmodel.stress.measured`: forces measured in the pelvic frame (§3.4).
- :mod:`hipmodel.stress.field`: the stress field and its resultant over the hemisphere.
- :mod:`hipmodel.stress.validity`: the validity limits and the reasons for a refusal.
"""

from __future__ import annotations

from hipmodel.stress.acetabular import AcetabularStress, acetabular_stress
from hipmodel.stress.contact import (
    StressResult,
    contact_stress,
    contact_stress_frontal,
    frontal_force,
    pole_angles,
)
from hipmodel.stress.field import hemisphere_load, stress_field
from hipmodel.stress.measured import measured_force_stress, pelvic_to_acetabular
from hipmodel.stress.pole import _D_COEF as _D_COEF
from hipmodel.stress.pole import _EPS_SWITCH as _EPS_SWITCH
from hipmodel.stress.pole import _PI_LO as _PI_LO
from hipmodel.stress.pole import _TABLE_D as _TABLE_D
from hipmodel.stress.pole import _TABLE_H as _TABLE_H
from hipmodel.stress.pole import _TABLE_N as _TABLE_N
from hipmodel.stress.pole import _TABLE_Y as _TABLE_Y
from hipmodel.stress.pole import _U_SERIES as _U_SERIES
from hipmodel.stress.pole import _UTABLE_D as _UTABLE_D
from hipmodel.stress.pole import _UTABLE_H as _UTABLE_H
from hipmodel.stress.pole import _UTABLE_N as _UTABLE_N
from hipmodel.stress.pole import _UTABLE_Y as _UTABLE_Y
from hipmodel.stress.pole import _frontal_complement as _frontal_complement
from hipmodel.stress.pole import _g as _g
from hipmodel.stress.pole import _G_dG as _G_dG
from hipmodel.stress.pole import _g_dg as _g_dg
from hipmodel.stress.pole import _hermite as _hermite
from hipmodel.stress.pole import _iterate as _iterate
from hipmodel.stress.pole import _newton as _newton
from hipmodel.stress.pole import _newton_u as _newton_u
from hipmodel.stress.pole import _ratios as _ratios
from hipmodel.stress.pole import _utable as _utable
from hipmodel.stress.pole import pole_angle
from hipmodel.stress.validity import MIN_FUNCTIONAL_ANGLE, MIN_FUNCTIONAL_ANGLE_DEG
from hipmodel.stress.validity import OUTSIDE as OUTSIDE
from hipmodel.stress.validity import TOO_SMALL as TOO_SMALL

# Besides __all__, the imports above re-export ("X as X") the names that other modules
# import from here: the solvers' tables and plain-arithmetic helpers shared with
# hipmodel._scalar, hipmodel._kernel and hipmodel._jit, the refusal reasons OUTSIDE and
# TOO_SMALL (hipmodel._kernel), and _g (tests).
__all__ = [
    "AcetabularStress",
    "StressResult",
    "pole_angle",
    "acetabular_stress",
    "contact_stress",
    "contact_stress_frontal",
    "frontal_force",
    "pelvic_to_acetabular",
    "measured_force_stress",
    "stress_field",
    "hemisphere_load",
    "pole_angles",
    "MIN_FUNCTIONAL_ANGLE",
    "MIN_FUNCTIONAL_ANGLE_DEG",
]
