"""One input schema per kind of analysis, in the clinician's units (mm, degrees, kg).

The ranges come from :data:`hipmodel.validation.PARAMETERS`, so the form, the REST API,
the CLI and the models all refuse the same values with the same message, which names
the field, its unit and the allowed range.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field

from app.core.numbers import finite_float
from hipmodel.validation import PARAMETERS

__all__ = ["NecrosisInput", "HipInputs", "ForceInputs", "clinical_field", "Side",
           "SIDE_FIELD_DESCRIPTION"]

#: The analysed hip. The models compute in the right-hip convention; a left hip is the
#: mirror image (the numbers are the same, the pictures are mirrored).
Side = Literal["left", "right"]
SIDE_FIELD_DESCRIPTION = (
    "analysed hip, left or right; omitted: the patient's recorded side when it names "
    "one hip, else not recorded (pictures in the right-hip convention)")


def _number(name: str):
    p = PARAMETERS[name]
    rng = f"between {p.minimum:g} and {p.maximum:g} {p.unit}"

    def check(v: Any) -> float:
        # Strict: JSON true or "32" is a client's mistake, not a number; NaN, ±Infinity
        # and 1e309 (parsed as inf) are refused here, before they reach the models.
        if isinstance(v, bool) or not isinstance(v, int | float):
            given = "true/false" if isinstance(v, bool) else (
                "text" if isinstance(v, str) else type(v).__name__)
            raise ValueError(f"{p.name} ({p.label}) must be a number {rng}; {given} was given")
        f = finite_float(v)  # also an integer of 400 digits (no float holds it)
        if f is None:
            raise ValueError(f"{p.name} ({p.label}) must be a finite number {rng}")
        return f

    return check


def _ranged(name: str):
    p = PARAMETERS[name]

    def check(v: float) -> float:
        if not (p.minimum <= v <= p.maximum):
            raise ValueError(p.message(v))
        return v

    return check


def clinical_field(name: str, *, optional: bool = False) -> Any:
    """Annotated float type of the parameter ``name`` with its range and unit: a JSON
    number (not a boolean or a string), finite, inside the range."""
    p = PARAMETERS[name]
    field = Field(
        default=None if optional else ...,
        description=f"{p.label} [{p.unit}], {p.minimum:g} to {p.maximum:g}",
        json_schema_extra={"minimum": p.minimum, "maximum": p.maximum, "unit": p.unit},
    )
    typ = Annotated[float, BeforeValidator(_number(name)), AfterValidator(_ranged(name))]
    return typ, field


def _f(name: str) -> Any:
    typ, field = clinical_field(name)
    return Annotated[typ, field]


def _opt(name: str) -> Any:
    typ, field = clinical_field(name, optional=True)
    return Annotated[typ | None, field]


class NecrosisInput(BaseModel):
    """Necrotic cap of the femoral head: centre (polar angle from the vertical, azimuth
    with 0° medial, 90° anterior, 180° lateral) and angular radius."""

    model_config = ConfigDict(extra="forbid")

    theta_deg: _f("necrosis_theta_deg")  # type: ignore[valid-type]
    phi_deg: _f("necrosis_phi_deg")  # type: ignore[valid-type]
    size_deg: _f("necrosis_size_deg")  # type: ignore[valid-type]


class HipInputs(BaseModel):
    """Radiograph measurements of one hip (reduction model + contact stress)."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "l_mm": 199.1,
                    "c_mm": 60.9,
                    "h_mm": 143.1,
                    "z_mm": 60.6,
                    "x_mm": 17.4,
                    "r_mm": 22.5,
                    "ce_deg": 32.0,
                    "weight_kg": 70.0,
                    "side": "right",
                    "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0},
                }
            ]
        },
    )

    l_mm: _f("l_mm")  # type: ignore[valid-type]
    c_mm: _f("c_mm")  # type: ignore[valid-type]
    h_mm: _f("h_mm")  # type: ignore[valid-type]
    z_mm: _f("z_mm")  # type: ignore[valid-type]
    x_mm: _f("x_mm")  # type: ignore[valid-type]
    r_mm: _f("r_mm")  # type: ignore[valid-type]
    ce_deg: _f("ce_deg")  # type: ignore[valid-type]
    weight_kg: _opt("weight_kg") = None  # type: ignore[valid-type]
    necrosis: NecrosisInput | None = None
    #: Not a model input (the numbers are those of the right-hip convention either way);
    #: stored in ``analyses.side``, not in ``analyses.inputs``.
    side: Side | None = Field(None, description=SIDE_FIELD_DESCRIPTION)

    def model_inputs(self) -> dict[str, Any]:
        """The model's inputs as stored in ``analyses.inputs`` (JSON, without ``side``)."""
        return self.model_dump(mode="json", exclude={"side"})


class ForceInputs(BaseModel):
    """A known (published or measured) frontal-plane resultant force, for the stress
    model alone."""

    model_config = ConfigDict(extra="forbid")

    force_bw: _f("force_bw")  # type: ignore[valid-type]
    theta_r_deg: _f("theta_r_deg")  # type: ignore[valid-type]
    r_mm: _f("r_mm")  # type: ignore[valid-type]
    ce_deg: _f("ce_deg")  # type: ignore[valid-type]
    weight_kg: _opt("weight_kg") = None  # type: ignore[valid-type]
    necrosis: NecrosisInput | None = None
