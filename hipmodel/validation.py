"""Physiological input ranges and the errors the models raise.

The ranges are stated in the clinician's units (mm, degrees, kg) because that is what
the messages must name; the models themselves take SI and convert with ``si_factor``.
They are wide enough for every adult and adolescent radiograph in the published series
(Mavčič et al. 2002: 146 normal and 56 dysplastic hips) and narrow enough to catch unit
slips (centimetres typed for millimetres, pounds for kilograms).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "Parameter",
    "PARAMETERS",
    "InputRangeError",
    "ModelDomainError",
    "check_range",
]


class InputRangeError(ValueError):
    """An input lies outside its documented physiological range.

    Attributes
    ----------
    field : str
        Name of the offending parameter (a key of :data:`PARAMETERS`).
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class ModelDomainError(ValueError):
    """The inputs are valid numbers, but the case is outside the model's validity
    (negative muscle-group tension, force pointing out of the acetabulum, necrotic cap
    beyond the rim ...). No number is given for such a case.

    Attributes
    ----------
    reason : str
        Short machine-readable code, e.g. ``"negative_group_tension"``.
    plain : str or None
        What it means for the reading, in plain words for a clinician (None where the
        message says it already).
    """

    def __init__(self, reason: str, message: str, plain: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason
        self.plain = plain


@dataclass(frozen=True)
class Parameter:
    """One model input: its clinical unit and allowed range.

    Attributes
    ----------
    name : str
        Field name used by the CLI, the API and the form (``l_mm``, ``ce_deg`` ...).
    label : str
        Human description with the symbol.
    unit : str
        Clinical unit as shown to the user.
    minimum, maximum : float
        Allowed range, inclusive [unit].
    si_factor : float
        Multiply the clinical value by this to obtain SI (m, rad, kg).
    """

    name: str
    label: str
    unit: str
    minimum: float
    maximum: float
    si_factor: float

    def message(self, value: float) -> str:
        """Message naming the field, its unit and the allowed range."""
        return (
            f"{self.name} ({self.label}) must be between {self.minimum:g} and "
            f"{self.maximum:g} {self.unit}; {value:g} {self.unit} was given"
        )


_MM = 1e-3
_DEG = np.pi / 180.0

PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("l_mm", "interhip distance l", "mm", 100.0, 300.0, _MM),
        Parameter("c_mm", "pelvic width C", "mm", 20.0, 120.0, _MM),
        Parameter("h_mm", "pelvic height H", "mm", 80.0, 220.0, _MM),
        Parameter("z_mm", "greater trochanter horizontal position z", "mm", 20.0, 120.0, _MM),
        Parameter("x_mm", "greater trochanter vertical position x", "mm", -40.0, 60.0, _MM),
        Parameter("r_mm", "femoral head radius r", "mm", 15.0, 40.0, _MM),
        Parameter("ce_deg", "centre-edge angle of Wiberg", "deg", -30.0, 70.0, _DEG),
        Parameter("weight_kg", "body mass", "kg", 20.0, 250.0, 1.0),
        Parameter("necrosis_theta_deg", "necrosis centre polar angle", "deg", 0.0, 90.0, _DEG),
        Parameter("necrosis_phi_deg", "necrosis centre azimuth", "deg", 0.0, 360.0, _DEG),
        Parameter("necrosis_size_deg", "necrosis angular radius", "deg", 1.0, 60.0, _DEG),
        Parameter("force_bw", "hip joint resultant force R/W_B", "BW", 0.1, 10.0, 1.0),
        Parameter("hole_size_deg", "cup hole angular radius ϑ0", "deg", 1.0, 45.0, _DEG),
        Parameter("hole_theta_deg", "cup hole centre, angle from the cup's pole", "deg",
                  0.0, 89.0, _DEG),
        Parameter("hole_phi_deg", "cup hole centre azimuth about the cup axis, 0 medial",
                  "deg", 0.0, 360.0, _DEG),
        Parameter("beta_deg", "acetabular orientation β, rotation about x", "deg",
                  -90.0, 90.0, _DEG),
        Parameter("gamma_deg", "acetabular orientation γ, rotation about z", "deg",
                  -180.0, 180.0, _DEG),
        Parameter("theta_r_deg", "inclination of R from the vertical", "deg", -45.0, 45.0, _DEG),
    )
}


def check_range(name: str, value: ArrayLike, *, si: bool = True) -> None:
    """Raise :class:`InputRangeError` if any value lies outside the range of ``name``.

    Parameters
    ----------
    name : str
        Key of :data:`PARAMETERS`.
    value : array_like
        Value(s) to check, in SI when ``si`` is true, else in the clinical unit.
    si : bool, optional
        Whether ``value`` is in SI units (m, rad).

    Examples
    --------
    >>> check_range("r_mm", 0.0225)
    >>> try:
    ...     check_range("r_mm", 0.225)
    ... except InputRangeError as exc:
    ...     print(exc)
    r_mm (femoral head radius r) must be between 15 and 40 mm; 225 mm was given
    """
    p = PARAMETERS[name]
    tol = 1e-9 * max(abs(p.minimum), abs(p.maximum), 1.0)
    # One hip: plain float comparisons (no array at all for a Python number).
    v = None if isinstance(value, float | int) else np.asarray(value, dtype=float)
    if v is None or v.size == 1:
        one = float(value) if v is None else float(v.flat[0])
        c = one / p.si_factor if si else one
        if p.minimum - tol <= c <= p.maximum + tol:
            return
        raise InputRangeError(name, p.message(c))
    clinical = v / p.si_factor if si else v
    bad = ~((clinical >= p.minimum - tol) & (clinical <= p.maximum + tol))
    if np.any(bad):
        first = float(np.ravel(clinical)[np.flatnonzero(np.ravel(bad))[0]])
        msg = p.message(first)
        if v.ndim and bad.sum() > 1:
            msg += f" ({int(bad.sum())} values out of range)"
        raise InputRangeError(name, msg)
