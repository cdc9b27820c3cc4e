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
    "Difference",
    "Provenance",
    "PatientPublic",
    "Page",
    "ErrorResponse",
    "ModelDomainErrorResponse",
    "ValidationErrorResponse",
    "CupStress",
    "CupSample",
    "CupResponse",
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
    """Contact stress on the articular sphere. Where the contact-stress model cannot
    describe the hip (``valid`` false) every value is null, never a number, and
    ``reason``/``message`` say why; the force and the centre-edge criterion are still
    given and the reading is incomplete."""

    valid: bool = Field(True, description="false: the stress model cannot describe the hip")
    reason: str | None = Field(
        None, description="force_outside_acetabulum or weight_bearing_area_too_small")
    message: str | None = Field(None, description="why there is no stress, in plain words")
    pole_theta_deg: float | None = Field(
        description="stress pole from the vertical, + lateral [deg]")
    pole_phi_deg: float | None = Field(
        description="pole azimuth: 0 medial, 90 anterior, 180 lateral")
    theta_a_deg: float | None = Field(description="pole from the acetabular axis [deg]")
    p0_bw: float | None = Field(description="p0/W_B [m⁻²]")
    pmax_bw: float | None = Field(description="peak stress p_max/W_B [m⁻²]")
    gradient_index_bw: float | None = Field(
        description="stress-gradient index G_p/W_B [m⁻³]")
    functional_angle_deg: float | None = Field(description="functional angle ϑ_F [deg]")
    pole_in_weight_bearing_area: bool | None
    pole_vector: list[float] | None = Field(
        description="unit vector of the pole, model frame")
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
    flags: bool | None = Field(None, description="evaluated and other than normal")
    ratio: float | None = Field(
        None, description="peak stress: the value as a multiple of the threshold [1]")
    against: str | None = Field(
        None, description="the value against its threshold in words, e.g. "
                          "'p_max 5.34 MPa = 2.7 × the 2 MPa threshold'")
    normal_range: str | None = Field(None, description="the normal range in words")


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
    flags: list[str] | None = Field(
        None, description="every category a criterion flags, most severe first")
    headline: str | None = Field(
        None, description="graded reading in words, e.g. 'at risk · dysplastic' or "
                          "'dysplastic — peak stress and stress gradient not evaluable'")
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
    headline: str | None = Field(
        None, description="graded reading in words: every flag, and what is not evaluable")
    flags: list[str] = Field(default_factory=list,
                             description="every category a criterion flags")
    complete: bool
    stress_message: str | None = Field(
        None, description="why the stress model gives no number for this hip (else null)")
    R_bw: float
    theta_R_deg: float
    pole_theta_deg: float | None = None
    pmax_bw: float | None = Field(None, description="p_max/W_B [m⁻²]")
    pmax_mpa: float | None = Field(None, description="p_max [MPa] (with body mass)")
    gradient_index_bw: float | None = Field(None, description="G_p/W_B [m⁻³]")
    gradient_index_mpa_per_m: float | None = None
    functional_angle_deg: float | None = None
    intact: IntactSummary | None = None


class UncertaintySigma(BaseModel):
    """Standard uncertainties (one SD) of the inputs, overriding the defaults of
    docs/uncertainty.md; 0 removes an input's uncertainty."""

    model_config = ConfigDict(extra="forbid")

    l_mm: float | None = Field(None, ge=0, le=50, description="interhip distance l [mm]")
    c_mm: float | None = Field(None, ge=0, le=50, description="pelvic width C [mm]")
    h_mm: float | None = Field(None, ge=0, le=50, description="pelvic height H [mm]")
    z_mm: float | None = Field(None, ge=0, le=50, description="trochanter z [mm]")
    x_mm: float | None = Field(None, ge=0, le=50, description="trochanter x [mm]")
    r_mm: float | None = Field(None, ge=0, le=10, description="femoral head radius r [mm]")
    ce_deg: float | None = Field(None, ge=0, le=30, description="centre-edge angle [deg]")
    magnification_pct: float | None = Field(
        None, ge=0, le=30, description="the film's magnification, common to every length [%]")
    weight_kg: float | None = Field(None, ge=0, le=50, description="body mass [kg]")


class UncertaintyOptions(BaseModel):
    """How the uncertainty of the results is computed."""

    model_config = ConfigDict(extra="forbid")

    sigma: UncertaintySigma = Field(default_factory=lambda: UncertaintySigma.model_validate({}))


class ComputeRequest(HipInputs):
    """``POST /api/v1/compute``: the hip's inputs and, optionally, the standard
    uncertainties of its measurements."""

    uncertainty: UncertaintyOptions | None = Field(
        None, description="standard uncertainties overriding the literature defaults")


class ComputeResults(Results):
    """The results of ``POST /api/v1/compute``, with how certain they are."""

    uncertainty: dict[str, Any] | None = Field(
        None, description="95 % intervals, the probability of each category of each "
        "criterion and each input's share of the variance of p_max over plausible "
        "measurements (Monte Carlo, fixed seed; docs/uncertainty.md); null when it "
        "cannot be computed, with `uncertainty_error` saying why")


class ComputeResponse(BaseModel):
    """``POST /api/v1/compute``: the validated inputs and their results."""

    inputs: HipInputs
    results: ComputeResults


class AnalysisCreate(HipInputs):
    """Inputs of a new stored analysis; ``previous_id`` marks it as a correction of an
    earlier analysis of the same patient (which stays unchanged)."""

    previous_id: int | None = Field(None, ge=1, le=2**31 - 1,
                                    description="id of the analysis this one corrects")

    def hip_inputs(self) -> HipInputs:
        """The computation inputs without the link."""
        return HipInputs.model_validate(self.model_dump(exclude={"previous_id"}))


class Difference(BaseModel):
    """A quantity whose recomputed value differs from the imported file's."""

    quantity: str = Field(description="dotted name as in the saved file, e.g. "
                                      "results.stress.pmax_bw")
    old: Any = Field(description="value in the file (null: not in the file)")
    new: Any = Field(description="value recomputed now (null: not computed any more)")


class Provenance(_Open):
    """Where an imported analysis came from; its results are the recomputation."""

    format: str = Field(description="json, csv (a saved analysis) or patient (a patient "
                                    "file)")
    original_id: int | None = Field(None, description="id in the installation that saved it")
    original_previous_id: int | None = None
    original_created_at: str | None = None
    original_created_by: str | None = None
    original_model_version: str = Field(description="model version of the file's results")
    original_superseded_by: int | None = Field(
        None, description="id of the analysis that superseded it in the source archive")
    tolerance: dict[str, float] = Field(
        description="relative (and, near zero, absolute) tolerance of the comparison")
    n_differences: int = Field(description="number of quantities that differ")
    differences: list[Difference] = Field(description="the first 200 of them")


class AnalysisPublic(BaseModel):
    """A stored analysis."""

    id: int
    patient_id: int | None
    previous_id: int | None = Field(None, description="the analysis this one corrects")
    superseded_by: int | None = Field(
        None, description="the analysis that corrects this one (null while current)")
    superseded_in_source: bool = Field(
        False, description="imported from an archive in which it was already superseded: "
                           "never current here")
    created_at: datetime
    created_by: str | None = Field(description="username of the author")
    model_version: str
    inputs: HipInputs
    results: Results
    summary: Summary
    provenance: Provenance | None = Field(
        None, description="set when the analysis was imported from a saved file")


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


class CupStress(_Open):
    """Stress of one cup (intact, or with the hole) for one force."""

    pmax_bw: float | None = Field(description="peak stress p_max/W_B [m⁻²]; null if not valid")
    p0_bw: float | None = Field(description="stress at the pole p0/W_B [m⁻²]")
    pole_theta_a_deg: float | None = Field(
        description="stress pole from the cup's pole (axis) Θ_a [deg]")
    pole_phi_a_deg: float | None = Field(
        description="stress pole azimuth about the cup's pole from the medial meridian, "
                    "0 to 360 [deg]")
    pole_in_hole: bool = Field(description="the stress pole lies in the hole")
    hole_unloaded: bool = Field(
        description="the whole hole lies more than 90° from the pole: no effect on the stress")
    valid: bool
    reason: str | None = Field(None, description="why not valid (machine-readable)")
    message: str | None = Field(None, description="why not valid, for the clinician")


class CupSample(_Open):
    """Intact cup and cup with the hole for one force."""

    t: float | None = Field(None, description="time [s] or % of the cycle (activity only)")
    R_bw: float | None = Field(description="|F|/W_B [1]")
    theta_Ra_deg: float | None = Field(description="load from the cup's pole ϑ_Ra [deg]")
    phi_Ra_deg: float | None = Field(description="load azimuth from the medial meridian [deg]")
    intact: CupStress
    with_hole: CupStress
    pmax_ratio: float | None = Field(description="p_max with the hole / intact [1]")
    pmax_change_pct: float | None = Field(description="relative change of p_max [%]")
    pole_shift_deg: float | None = Field(description="angle between the two poles [deg]")
    hole_margin_deg: float | None = Field(
        description="angular distance of the hole from the border of the loaded area [deg]")
    valid: bool = Field(description="both cups inside the model's validity")


class CupMaximum(BaseModel):
    index: int
    t: float
    value: float


class CupResponse(_Open):
    """``POST /api/v1/cup``: ``result`` for one force, or ``samples`` and ``maxima`` for an
    activity (``kind`` says which)."""

    kind: str = Field(description="force or activity")
    inputs: dict[str, Any] = Field(description="the validated inputs")
    settings: dict[str, Any] = Field(description="hole, orientation, r, frame and units")
    force_pbw: list[float] | None = None
    result: CupSample | None = Field(None, description="one force")
    samples: list[CupSample] | None = Field(None, description="activity: one per sample")
    maxima: dict[str, CupMaximum | None] | None = Field(
        None, description="activity: largest intact_pmax_bw, with_hole_pmax_bw, pmax_ratio")
    invalid_samples: int | None = Field(
        None, description="activity: samples outside either model's validity")
