"""Public shapes of the REST API (documented in OpenAPI).

The result models describe the JSON contract of :func:`app.services.compute.compute`;
they allow extra keys so that a newer model version adding a quantity does not break
older clients.
"""

from __future__ import annotations

from datetime import date, datetime
from typing import Any, Generic, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from app.schemas.inputs import HipInputs

__all__ = [
    "ForceResult",
    "StressResult",
    "Criterion",
    "Classification",
    "Results",
    "ComputeResponse",
    "AnalysisCreate",
    "AnalysisPublic",
    "PatientPublic",
    "Page",
    "ErrorResponse",
    "ModelDomainErrorResponse",
    "ValidationErrorResponse",
]

T = TypeVar("T")


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class ForceResult(_Open):
    """Hip joint resultant force of the reduction model, in body weights."""

    R_bw: float = Field(description="|R|/W_B [1]")
    theta_R_deg: float = Field(description="inclination of R from the vertical [deg]")
    R_components_bw: list[float] = Field(
        description="R/W_B in the model frame [x down, y posterior, z medial] [1]")
    group_tensions_bw_per_m2: dict[str, float] | None = Field(
        None, description="tension of the anterior/middle/posterior group / W_B [m⁻²]")
    muscle_forces_bw: dict[str, float] | None = Field(
        None, description="force of each muscle / W_B [1]")


class StressResult(_Open):
    """Contact stress on the articular sphere."""

    pole_theta_deg: float = Field(description="stress pole from the vertical, + lateral [deg]")
    pole_phi_deg: float = Field(description="pole azimuth: 0 medial, 90 anterior, 180 lateral")
    theta_a_deg: float = Field(description="pole from the acetabular axis [deg]")
    p0_bw: float = Field(description="p0/W_B [m⁻²]")
    pmax_bw: float = Field(description="peak stress p_max/W_B [m⁻²]")
    gradient_index_bw: float = Field(description="stress-gradient index G_p/W_B [m⁻³]")
    functional_angle_deg: float = Field(description="functional angle ϑ_F [deg]")
    pole_in_weight_bearing_area: bool
    pole_vector: list[float] = Field(description="unit vector of the pole, model frame")
    p0_mpa: float | None = Field(None, description="p0 with the body weight [MPa]")
    pmax_mpa: float | None = Field(None, description="p_max with the body weight [MPa]")
    gradient_index_mpa_per_m: float | None = Field(None, description="G_p [MPa/m]")


class NecrosisStressResult(_Open):
    """Stress with the necrotic cap unloaded (``valid`` false: reason and message only)."""

    valid: bool
    pole_in_cap: bool | None = None
    reason: str | None = None
    message: str | None = None


class Criterion(_Open):
    """One criterion of the clinical reading, with the rule (thresholds) it applied."""

    name: str
    value: float | None
    unit: str
    category: str
    rule: str


class Classification(_Open):
    """Clinical reading: overall category and the criteria behind it."""

    overall: str
    criteria: list[Criterion]


class Results(_Open):
    """Result object of the JSON contract (same keys as ``hipstress analyse --json``)."""

    force: ForceResult
    stress: StressResult
    necrosis_stress: NecrosisStressResult | None = None
    classification: Classification
    body_weight_n: float | None = Field(None, description="body weight W_B [N]")
    model_version: str


class ComputeResponse(BaseModel):
    """``POST /api/v1/compute``: the validated inputs and their results."""

    inputs: HipInputs
    results: Results


class AnalysisCreate(HipInputs):
    """Inputs of a new stored analysis; ``previous_id`` marks it as a correction of an
    earlier analysis of the same patient (which stays unchanged)."""

    previous_id: int | None = Field(None, ge=1, le=2**31 - 1,
                                    description="id of the analysis this one corrects")

    def hip_inputs(self) -> HipInputs:
        """The computation inputs without the link."""
        return HipInputs.model_validate(self.model_dump(exclude={"previous_id"}))


class AnalysisPublic(BaseModel):
    """A stored analysis."""

    id: int
    patient_id: int | None
    previous_id: int | None = None
    created_at: datetime
    created_by: str | None = Field(description="username of the author")
    model_version: str
    inputs: HipInputs
    results: Results


class PatientPublic(BaseModel):
    """A patient record."""

    model_config = ConfigDict(from_attributes=True)

    id: int
    identifier: str
    name: str | None
    sex: str | None
    birth_date: date | None
    side: str | None
    notes: str | None
    created_at: datetime
    deleted_at: datetime | None = Field(None, description="soft delete (admins only see)")


class Page(BaseModel, Generic[T]):
    """One page of a list."""

    items: list[T]
    total: int = Field(description="number of matching records")
    limit: int
    offset: int


class ErrorResponse(BaseModel):
    """An error with a human-readable ``detail``."""

    detail: str


class ModelDomainDetail(BaseModel):
    reason: str = Field(description="machine-readable code, e.g. negative_group_tension")
    message: str = Field(description="explanation for the clinician")


class ModelDomainErrorResponse(BaseModel):
    """The inputs are valid, but the hip lies outside the model's validity."""

    detail: ModelDomainDetail


class ValidationErrorItem(BaseModel):
    loc: list[str | int]
    msg: str = Field(description="names the field, its unit and the allowed range")
    type: str
    input: Any = None


class ValidationErrorResponse(BaseModel):
    """Invalid request: each error names the field, its unit and the allowed range."""

    detail: list[ValidationErrorItem]
