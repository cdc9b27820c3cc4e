"""Inputs of the physiognomic cup (docs/cup.md), in the clinician's units.

The hole and the orientation use the ranges of :data:`hipmodel.validation.PARAMETERS`
(``hole_size_deg``, ``hole_theta_deg``, ``hole_phi_deg``, ``beta_deg``, ``gamma_deg``,
``r_mm``); a force component is a number of % body weight within ±:data:`MAX_FORCE_PBW`.
"""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from app.core.numbers import finite_float
from app.schemas.inputs import clinical_field
from app.services.cup import DEFAULTS, MAX_CUP_SAMPLES, CupSettings
from hipmodel.validation import PARAMETERS

__all__ = ["HoleInput", "CupActivityInput", "CupGeometry", "CupInputs", "MAX_FORCE_PBW"]

#: Largest magnitude of a force component [% BW] (stumbling reaches some 900 % BW).
MAX_FORCE_PBW = 2000.0


def _with_default(name: str, default: float) -> Any:
    typ, _ = clinical_field(name)
    p = PARAMETERS[name]
    return Annotated[typ, Field(
        default=default,
        description=f"{p.label} [{p.unit}], {p.minimum:g} to {p.maximum:g}; default {default:g}",
        json_schema_extra={"minimum": p.minimum, "maximum": p.maximum, "unit": p.unit})]


def _component(v: Any) -> float:
    rng = f"between {-MAX_FORCE_PBW:g} and {MAX_FORCE_PBW:g} % BW"
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"a force component (pelvic frame, % body weight) must be a "
                         f"number {rng}")
    f = finite_float(v)
    if f is None or not -MAX_FORCE_PBW <= f <= MAX_FORCE_PBW:
        given = f"{f!r}" if f is not None else "a number beyond that"
        raise ValueError(f"a force component (pelvic frame, % body weight) must be {rng}; "
                         f"{given} was given")
    return f


def _time(v: Any) -> float:
    f = finite_float(v)
    if f is None:
        raise ValueError("a time (s or % of the cycle) must be a finite number")
    return f


Component = Annotated[float, BeforeValidator(_component),
                      Field(description=f"% body weight, |value| ≤ {MAX_FORCE_PBW:g}",
                            json_schema_extra={"minimum": -MAX_FORCE_PBW,
                                               "maximum": MAX_FORCE_PBW, "unit": "% BW"})]
Force = Annotated[list[Component], Field(
    min_length=3, max_length=3,
    description="force on the femoral head (Fx, Fy, Fz), pelvic frame of Bergmann 2001 "
                "(x medial, y anterior, z superior) [% body weight]")]
Time = Annotated[float, BeforeValidator(_time)]


class HoleInput(BaseModel):
    """The non-weight-bearing hole, fixed to the acetabulum: angular radius ϑ0, its
    centre ϑH from the cup's pole and φH about the pole from the medial meridian."""

    model_config = ConfigDict(extra="forbid")

    size_deg: _with_default("hole_size_deg", DEFAULTS.hole_size_deg)  # type: ignore[valid-type]
    theta_deg: _with_default("hole_theta_deg", DEFAULTS.hole_theta_deg)  # type: ignore[valid-type]
    phi_deg: _with_default("hole_phi_deg", DEFAULTS.hole_phi_deg)  # type: ignore[valid-type]


class CupActivityInput(BaseModel):
    """A force series: one time (s or % cycle) and one force per sample."""

    model_config = ConfigDict(extra="forbid")

    t: Annotated[list[Time], Field(min_length=1, max_length=MAX_CUP_SAMPLES,
                                   description="time [s] or % of the cycle")]
    force_pbw: Annotated[list[Force], Field(min_length=1, max_length=MAX_CUP_SAMPLES,
                                            description="one force per sample [% BW]")]

    @model_validator(mode="after")
    def _same_length(self) -> CupActivityInput:
        if len(self.t) != len(self.force_pbw):
            raise ValueError(f"activity: t has {len(self.t)} samples and force_pbw "
                             f"{len(self.force_pbw)}; one force per time is needed")
        return self


class CupGeometry(BaseModel):
    """The cup: its hole, the orientation of the acetabulum and the radius."""

    model_config = ConfigDict(extra="forbid")

    hole: HoleInput = Field(default_factory=lambda: HoleInput.model_validate({}))
    beta_deg: _with_default("beta_deg", DEFAULTS.beta_deg)  # type: ignore[valid-type]
    gamma_deg: _with_default("gamma_deg", DEFAULTS.gamma_deg)  # type: ignore[valid-type]
    r_mm: _with_default("r_mm", DEFAULTS.r_mm)  # type: ignore[valid-type]

    def settings(self) -> CupSettings:
        """The cup of these inputs."""
        return CupSettings(self.hole.size_deg, self.hole.theta_deg, self.hole.phi_deg,
                           self.beta_deg, self.gamma_deg, self.r_mm)


class CupInputs(CupGeometry):
    """A cup with a hole against the intact cup: one force (``force_pbw``) or an activity
    (``activity``), exactly one of them."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={"examples": [
            {"hole": {"size_deg": 20.0, "theta_deg": 40.0, "phi_deg": 0.0},
             "beta_deg": 49.4, "gamma_deg": 70.3, "r_mm": 27.0,
             "force_pbw": [-49.9, 0.0, -234.8]},
        ]},
    )

    force_pbw: Force | None = None
    activity: CupActivityInput | None = None

    @model_validator(mode="after")
    def _one_load(self) -> CupInputs:
        if (self.force_pbw is None) == (self.activity is None):
            raise ValueError("give exactly one of force_pbw (one force, % BW) and activity "
                             "(t and force_pbw per sample)")
        return self
