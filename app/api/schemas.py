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
    "Summary",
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
    """One criterion of the clinical reading, with the threshold it applied and why."""

    name: str = Field(description="centre_edge_angle, stress_gradient or peak_stress")
    value: float | None = Field(description="the hip's value [unit]; null if not evaluated")
    unit: str = Field(description="deg, m^-3, MPa (with body mass) or m^-2 (without)")
    category: str = Field(
        description="normal, borderline, dysplastic, at_risk or not_evaluated")
    evaluated: bool = True
    threshold: float | None = Field(None, description="threshold applied [unit]")
    basis: str | None = Field(
        None, description="peak stress: absolute (2 MPa with the body weight) or normalised "
                          "(p_max/W_B against 2912.5 m^-2 without a body mass)")
    rule: str
    explanation: str | None = Field(None, description="what it measures, threshold, source")
    reason: str | None = Field(None, description="why it was not evaluated")


class Classification(_Open):
    """Clinical reading: overall category and the three criteria behind it."""

    overall: str = Field(
        description="normal, borderline, dysplastic, at_risk, or incomplete when a "
                    "criterion could not be evaluated")
    basis: str = Field("intact", description="intact, or necrosis: the necrotic head was read")
    complete: bool = True
    evaluated_overall: str | None = Field(
        None, description="category from the evaluated criteria (= overall when complete)")
    criteria: list[Criterion]
    note: str | None = None


class Results(_Open):
    """Result object of the JSON contract (same keys as ``hipstress analyse --json``)."""

    force: ForceResult
    stress: StressResult
    necrosis_stress: NecrosisStressResult | None = None
    classification: Classification = Field(
        description="the reading of the hip as it is (with a necrosis: the necrotic head)")
    classification_intact: Classification | None = Field(
        None, description="with a necrosis: the reading of the intact head")
    body_weight_n: float | None = Field(None, description="body weight W_B [N]")
    model_version: str


class IntactSummary(BaseModel):
    """The intact head beside the necrotic one."""

    pole_theta_deg: float | None = None
    pmax_bw: float | None = None
    pmax_mpa: float | None = None
    gradient_index_bw: float | None = None
    gradient_index_mpa_per_m: float | None = None
    functional_angle_deg: float | None = None
    reading: str | None = None


class Summary(BaseModel):
    """Headline of an analysis: the patient's state (with a necrosis the necrotic head;
    its stress values are null when it could not be evaluated), the intact head beside."""

    basis: str = Field(description="intact or necrosis")
    reading: str
    complete: bool
    R_bw: float
    theta_R_deg: float
    pole_theta_deg: float | None = None
    pmax_bw: float | None = Field(None, description="p_max/W_B [m⁻²]")
    pmax_mpa: float | None = Field(None, description="p_max [MPa] (with body mass)")
    gradient_index_bw: float | None = Field(None, description="G_p/W_B [m⁻³]")
    gradient_index_mpa_per_m: float | None = None
    functional_angle_deg: float | None = None
    intact: IntactSummary | None = None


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
    previous_id: int | None = Field(None, description="the analysis this one corrects")
    superseded_by: int | None = Field(
        None, description="the analysis that corrects this one (null while current)")
    created_at: datetime
    created_by: str | None = Field(description="username of the author")
    model_version: str
    inputs: HipInputs
    results: Results
    summary: Summary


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
