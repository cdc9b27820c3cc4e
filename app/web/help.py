"""``/help``: what every input and result means, how to measure the inputs on the AP
radiograph, the clinical reading's criteria, the models' limits and the references;
``/help/models`` serves the model documentation (``docs/models.md``) it cites.

Numbers are never retyped here: ranges come from :data:`hipmodel.validation.PARAMETERS`,
thresholds, normal ranges and population means from :mod:`hipmodel.indices` (its
registry :data:`~hipmodel.indices.RULES`, which the reading, the pages and the reports
use too), the criteria's rules and
explanations from :func:`hipmodel.indices.classify` itself, so the page cannot disagree
with what the product computes.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Annotated, Any

from fastapi import APIRouter, Request
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, Response
from markupsafe import Markup

from app.api.deps import PageUser
from app.core.resources import asset_dir
from app.services.errors import NotFound
from app.web.pages import HIP_FIELDS, OPTIONAL_FIELDS, form_fields
from app.web.render import render
from hipmodel.cup import REASONS as CUP_REASONS
from hipmodel.force import resultant_force
from hipmodel.indices import (
    CARTILAGE_DAMAGE_THRESHOLD_PA,
    CE_BORDERLINE_DEG,
    CE_DYSPLASTIC_DEG,
    DISCLAIMER,
    GRAVITY,
    PEAK_STRESS_THRESHOLD_BW,
    POPULATION_MEANS,
    RULES,
    classify,
)
from hipmodel.muscles import REFERENCE_PELVIS_M
from hipmodel.stress import MIN_FUNCTIONAL_ANGLE_DEG
from hipmodel.validation import PARAMETERS

__all__ = ["router", "INPUT_HELP", "PATIENT_HELP", "DOMAIN_ERRORS", "REFERENCES", "MODELS_DOC",
           "schematic_for"]

router = APIRouter(include_in_schema=False)

#: The model documentation the help cites (package data of the wheel).
MODELS_DOC = asset_dir("docs") / "models.md"
_FIGURES = MODELS_DOC.parent / "figures"

#: How each input is obtained; measured in the frontal plane whose horizontal is the
#: line through both femoral head centres (docs/models.md §2).
INPUT_HELP: dict[str, str] = {
    "l_mm": "Distance between the centres of the two femoral heads. Fit a circle to each "
            "head's contour; l is the distance between the two circle centres. This line "
            "is the horizontal of every other measurement.",
    "c_mm": "Pelvic width: horizontal distance from the centre of the analysed femoral "
            "head to the most lateral point of the iliac wing of the same side.",
    "h_mm": "Pelvic height: vertical distance (perpendicular to the interhip line) from "
            "the centre of the femoral head to the highest point of the iliac crest of "
            "the same side.",
    "z_mm": "Horizontal distance from the centre of the femoral head to the most lateral "
            "point of the greater trochanter (the effective attachment point of the "
            "abductors), lateral positive.",
    "x_mm": "Vertical distance from the centre of the femoral head down to that "
            "trochanteric point; positive when the point lies below the head centre, "
            "negative above it.",
    "r_mm": "Radius of the femoral head: the radius of the circle fitted to the head's "
            "contour (in mm at the radiograph's true scale, like every length here).",
    "ce_deg": "Wiberg's centre-edge angle: the angle at the centre of the femoral head "
              "between the vertical (perpendicular to the interhip line) and the line "
              "to the lateral edge of the acetabular roof; positive when the edge lies "
              "lateral of the vertical.",
    "weight_kg": "The patient's body mass (not measured on the radiograph). Optional: with "
                 "it the stresses are also given in MPa and the peak stress is compared "
                 "with the absolute cartilage threshold.",
    "necrosis_theta_deg": "Polar angle of the centre of the necrotic (collapsed, "
                          "non-weight-bearing) cap, from the vertical through the head "
                          "centre, e.g. from the radiograph or an MRI.",
    "necrosis_phi_deg": "Azimuth of the cap centre around the vertical: 0° medial, "
                        "90° anterior, 180° lateral.",
    "necrosis_size_deg": "Angular radius of the cap: half the angle the necrotic area "
                         "subtends at the head centre.",
    "force_bw": "A given hip joint force R/W_B (API only: the stress model from a force "
                "measured elsewhere, instead of the reduction model).",
    "theta_r_deg": "Inclination of that given force from the vertical, positive "
                   "laterally (API only).",
}

#: What each field of the patient record is for; constraints are read from
#: :class:`app.services.patients.PatientData` by :func:`_patient_help`.
PATIENT_HELP: dict[str, tuple[str, str]] = {
    "identifier": ("Identifier (MRN)",
                   "The hospital's medical record number. Required and unique: two "
                   "records cannot share it, whatever the letter case (\"ab12\" and "
                   "\"AB12\" are the same patient). In FHIR exports it is the Patient "
                   "identifier, in the namespace the administrator configured."),
    "name": ("Name",
             "The patient's name as the hospital writes it. Optional. The search finds it "
             "without accents or letter case (\"ziga\" finds \"Žiga\")."),
    "sex": ("Sex",
            "Administrative sex, as in the hospital record (FHIR Patient.gender). "
            "Optional; it does not enter any computation."),
    "birth_date": ("Birth date",
                   "Optional; shown on the record and the report, exported as "
                   "FHIR Patient.birthDate. It does not enter any computation."),
    "side": ("Hip(s) of interest",
             "Left, right or both. Each analysis records the hip it analyses (the side "
             "chosen on the analysis form, the API's side, the CLI's --side); this field "
             "is only the default when an analysis names no side and the record names one "
             "hip. With \"both\" an analysis must name its side. The models are formulated "
             "for a right hip; a left hip is analysed the same way and its figures and 3D "
             "view are drawn mirrored, labelled L/R. An analysis without a side says "
             "\"right-hip convention (side not recorded)\". Exported as the SNOMED CT "
             "laterality of the results."),
    "notes": ("Notes",
              "Free text for the clinical team (API and archive files)."),
}

_SYMBOLS: dict[str, tuple[str, str]] = {
    n: (s, lab) for n, s, lab in HIP_FIELDS + OPTIONAL_FIELDS} | {
    "force_bw": ("R/W_B", "Given resultant force"),
    "theta_r_deg": ("ϑ_R", "Given inclination of R"),
}


def _means(key: str) -> dict[str, float]:
    return {group: POPULATION_MEANS[group][key] for group in ("normal", "dysplastic")}


def _e5(value: float) -> str:
    """``-44500.0`` → ``−0.445 ×10⁵``, the way the papers print gradient indices."""
    return f"{value / 1e5:+.3f} ×10⁵".replace("-", "−")


def _reference_force() -> tuple[float, float]:
    import numpy as np

    ref = REFERENCE_PELVIS_M
    res = resultant_force(ref["l"], ref["C"], ref["H"], ref["z"], ref["x"])
    return float(res.magnitude), float(np.degrees(res.theta_R))


def _result_help() -> list[dict[str, Any]]:
    r_ref, theta_ref = _reference_force()
    pm, gp, tf = _means("pmax_bw"), _means("gradient_index_bw"), _means("functional_angle_deg")
    mass = 70.0  # the dissertation's reference body mass for the normalised threshold
    return [
        {"key": "R_bw", "symbol": "R/W_B", "name": "Hip joint resultant force", "unit": "—",
         "meaning": "The force the upper body exerts on the femoral head in one-legged "
                    "stance, in multiples of body weight (reduction model, nine "
                    "effective muscles in three groups).",
         "normal": f"Reference pelvis: {r_ref:.3f}. A wide pelvis (large C) or a short "
                   "lever of the abductors (small z) raises it.",
         "section": "2. Resultant hip force: the reduction model"},
        {"key": "theta_R_deg", "symbol": "ϑ_R", "name": "Inclination of R", "unit": "°",
         "meaning": "Angle of R from the vertical in the frontal plane, positive laterally "
                    "(the force leans medially into the acetabulum).",
         "normal": f"Reference pelvis: {theta_ref:.2f}°. The stress model needs "
                   "ϑ_CE + ϑ_R > 0.",
         "section": "2. Resultant hip force: the reduction model"},
        {"key": "pole_theta_deg", "symbol": "Θ", "name": "Position of the stress pole",
         "unit": "°",
         "meaning": "Angle of the point of highest contact stress (the pole of the cosine "
                    "distribution) from the vertical, positive laterally. When Θ exceeds "
                    "ϑ_CE the pole lies beyond the acetabular rim and the peak sits on the "
                    "rim.",
         "normal": "Θ below ϑ_CE: the pole inside the weight-bearing area.",
         "section": "3. Contact stress: the cosine model"},
        {"key": "pmax_bw", "symbol": "p_max/W_B", "name": "Peak contact stress, normalised",
         "unit": "m⁻²",
         "meaning": "Highest contact stress in the hip divided by body weight; needs no "
                    "body mass, so hips of different patients compare directly.",
         "normal": f"Normal range {RULES['peak_stress_normalised'].bound} without a body "
                   f"mass. Population means {pm['normal']:g} m⁻² (normal) and "
                   f"{pm['dysplastic']:g} m⁻² (dysplastic hips). Above "
                   f"{PEAK_STRESS_THRESHOLD_BW:g} m⁻², which is "
                   f"{CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6:g} MPa at {mass:g} kg, the "
                   "hip reads at risk when no body mass is given.",
         "section": "3. Contact stress: the cosine model"},
        {"key": "pmax_mpa", "symbol": "p_max", "name": "Peak contact stress", "unit": "MPa",
         "meaning": f"p_max/W_B times the body weight W_B = {GRAVITY:g} m/s² · m; shown "
                    "only when a body mass is given.",
         "normal": f"Normal range {RULES['peak_stress'].bound}. Above "
                   f"{CARTILAGE_DAMAGE_THRESHOLD_PA / 1e6:g} MPa, the long-term "
                   "damage threshold of articular cartilage, the hip reads at risk.",
         "section": "5. Clinical reading"},
        {"key": "gradient_index_bw", "symbol": "G_p/W_B", "name": "Stress-gradient index, "
         "normalised", "unit": "m⁻³",
         "meaning": "Slope of the contact stress at the lateral acetabular rim divided by "
                    "body weight. Positive when the stress rises towards the rim, i.e. the "
                    "pole lies outside the weight-bearing area.",
         "normal": f"Normal range {RULES['stress_gradient'].bound}; > 0 dysplastic. "
                   f"Population means {_e5(gp['normal'])} m⁻³ "
                   f"(normal) and {_e5(gp['dysplastic'])} m⁻³ (dysplastic).",
         "section": "3. Contact stress: the cosine model"},
        {"key": "gradient_index_mpa_per_m", "symbol": "G_p", "name": "Stress-gradient index",
         "unit": "MPa/m",
         "meaning": "G_p/W_B times the body weight; shown only when a body mass is given.",
         "normal": "Its sign reads as for G_p/W_B.",
         "section": "3. Contact stress: the cosine model"},
        {"key": "functional_angle_deg", "symbol": "ϑ_F",
         "name": "Functional angle of the weight-bearing area", "unit": "°",
         "meaning": "Size of the loaded part of the acetabulum, ϑ_F = 90° + ϑ_CE − Θ "
                    "(area / 2r²); a small angle means a small area carries the load.",
         "normal": f"Population means {tf['normal']:g}° (normal) and "
                   f"{tf['dysplastic']:g}° (dysplastic).",
         "section": "3. Contact stress: the cosine model"},
    ]


#: Reasons the models give instead of a number (``ModelDomainError.reason`` and the
#: necrosis result's ``reason``), with the section of docs/models.md that explains them.
DOMAIN_ERRORS = [
    ("negative_group_tension", "A muscle group would have to push, not pull, to balance "
     "this pelvis: no result from the reduction model. Check l, C, H, z and x.",
     "2. Resultant hip force: the reduction model"),
    ("force_outside_acetabulum", "The resultant force points out of the acetabular "
     "hemisphere (ϑ_CE + ϑ_R ≤ 0): the cosine model cannot carry it. The analysis is "
     "still computed and stored: the force, and the centre-edge criterion; the stress "
     "criteria are not evaluated, the reading is incomplete.",
     "3. Contact stress: the cosine model"),
    ("weight_bearing_area_too_small", "The weight-bearing area is a band narrower than "
     f"a functional angle ϑ_F of {MIN_FUNCTIONAL_ANGLE_DEG:g}° (in the frontal plane: "
     "ϑ_CE + ϑ_R below about 3.3°): the thin-layer cosine model does not describe so "
     "narrow a contact, so no stress is given; as above, the force and the centre-edge "
     "criterion are, and the reading is incomplete.",
     "3. Contact stress: the cosine model"),
    ("cap_beyond_lateral_rim", "The necrotic cap leaves the acetabular hemisphere (for a "
     "lateral cap ϑ_N + ϑ_0 > ϑ_CE): the necrotic head is not evaluated.",
     "4. Necrosis of the femoral head"),
    ("cap_crosses_medial_border", "Part of the cap lies more than 90° from the stress "
     "pole: the necrotic head is not evaluated.", "4. Necrosis of the femoral head"),
    ("no_solution", "No stress pole balances the force with this cap, even after the "
     "numerical check: the necrotic head is not evaluated.",
     "4. Necrosis of the femoral head"),
    # the physiognomic cup (research page; docs/cup.md), its texts from the model itself
    *((code, CUP_REASONS[code][0].upper() + CUP_REASONS[code][1:] + ".", None)
      for code in ("hole_beyond_rim", "hole_crosses_loaded_border",
                   "medial_direction_along_axis")),
]

#: Literature the models and the reading rest on (docs/models.md, References).
REFERENCES = [
    "Wiberg G (1939). Studies on dysplastic acetabula and congenital subluxation of the "
    "hip joint. Acta Chir Scand 83 (Suppl 58).",
    "Iglič A, Srakar F, Antolič V (1993). Influence of the pelvic shape on the "
    "biomechanical status of the hip. Clin Biomech 8:223–224.",
    "Ipavec M, Brand RA, Pedersen DR, et al. (1999). Mathematical modelling of stress in "
    "the hip during gait. J Biomech 32:1229–1235.",
    "Iglič A, Kralj-Iglič V (1999). Computer system for determination of hip joint contact "
    "stress distribution from standard AP pelvic radiograph. Radiol Oncol 33:263–266.",
    "Mavčič B, Pompe B, Antolič V, et al. (2002). Mathematical estimation of stress "
    "distribution in normal and dysplastic human hips. J Orthop Res 20:1025–1030.",
    "Pompe B, Daniel M, Sochor M, et al. (2003). Gradient of contact stress in normal and "
    "dysplastic human hips. Med Eng Phys 25:379–385.",
    "Daniel M (2004). Mathematical simulation of the hip joint loading. Dissertation, "
    "Czech Technical University in Prague.",
]


def _criteria() -> list[dict[str, Any]]:
    """Rule and explanation of every criterion, as the reading states them, with both
    forms of the peak-stress criterion (with and without a body mass)."""
    without = classify(CE_BORDERLINE_DEG + 5, -1.0, 1.0).criteria
    with_mass = classify(CE_BORDERLINE_DEG + 5, -1.0, 1.0, 70 * GRAVITY).criteria
    out = [{"name": c.name, "rule": c.rule, "explanation": c.explanation,
            "normal_range": c.normal_range,
            "when": "without a body mass" if c.name == "peak_stress" else None}
           for c in without]
    peak = next(c for c in with_mass if c.name == "peak_stress")
    out.append({"name": peak.name, "rule": peak.rule, "explanation": peak.explanation,
                "normal_range": peak.normal_range,
                "when": "with a body mass (here 70 kg)"})
    return out


def _patient_help() -> list[dict[str, Any]]:
    """One entry per field of the patient record, with the constraints the service
    enforces (length, choices, date range) read from its model."""
    import typing

    from app.services.patients import PatientData

    out = []
    for name, info in PatientData.model_fields.items():
        label, how = PATIENT_HELP[name]
        rules = []
        for meta in info.metadata:
            if getattr(meta, "max_length", None):
                rules.append(f"up to {meta.max_length} characters")
        choices = [a for a in typing.get_args(info.annotation) if a is not type(None)]
        literals = [v for a in choices for v in typing.get_args(a)] or None
        if literals and all(isinstance(v, str) for v in literals):
            rules.append("one of " + ", ".join(literals))
        if name == "birth_date":
            rules.append("1890-01-01 to today")
        out.append({"name": name, "label": label, "how": how,
                    "required": info.is_required(), "rules": "; ".join(rules)})
    return out


@lru_cache(maxsize=1)
def _content() -> dict[str, Any]:
    inputs = []
    for f in form_fields([(n, *_SYMBOLS[n]) for n in INPUT_HELP]):
        p = PARAMETERS[f["name"]]
        inputs.append({**f, "how": INPUT_HELP[f["name"]], "parameter": p.label,
                       "api_only": f["name"] in ("force_bw", "theta_r_deg")})
    return {"inputs": inputs, "patient_fields": _patient_help(), "results": _result_help(),
            "criteria": _criteria(),
            "domain_errors": DOMAIN_ERRORS, "references": REFERENCES,
            "disclaimer": DISCLAIMER, "ce_dysplastic": f"{CE_DYSPLASTIC_DEG:g}",
            "ce_borderline": f"{CE_BORDERLINE_DEG:g}"}


_DIM = re.compile(r'<g class="dim" id="dim-([^"]+)" data-field="([^"]*)">')


def schematic_for(source: str, name: str, label: str) -> Markup | None:
    """The form's schematic radiograph (``templates/_schematic.svg``) with the dimension
    of ``name`` highlighted, its ids made unique so that many fit on one page; None when
    the parameter is not drawn."""
    fields = {f for m in _DIM.finditer(source) for f in m.group(2).split()}
    if name not in fields:
        return None

    def dim(m: re.Match[str]) -> str:
        on = name in m.group(2).split()
        return (f'<g class="dim{" active" if on else ""}" id="help-{name}-dim-{m.group(1)}"'
                f' data-field="{m.group(2)}">')

    svg = _DIM.sub(dim, source)
    svg = svg.replace('id="schematic"', f'id="schematic-{name}"', 1)
    svg = svg.replace('class="schematic"', 'class="schematic help-schematic"', 1)
    for ident in ("schematic-title", "schematic-desc", "tick"):
        svg = svg.replace(f'id="{ident}"', f'id="{ident}-{name}"')
        svg = svg.replace(f"#{ident})", f"#{ident}-{name})")
        svg = svg.replace(f'"{ident} ', f'"{ident}-{name} ').replace(f' {ident}"',
                                                                      f' {ident}-{name}"')
    svg = re.sub(r"<desc([^>]*)>[^<]*</desc>",
                 lambda m: f"<desc{m.group(1)}>Highlighted: {label}.</desc>", svg, count=1)
    return Markup(svg)


@router.get("/help")
def help_page(request: Request, user: PageUser) -> Response:
    content = _content()
    env = request.app.state.templates.env
    source = env.loader.get_source(env, "_schematic.svg")[0]
    pictures = {f["name"]: schematic_for(source, f["name"], f["label"])
                for f in content["inputs"]}
    return render(request, "help.html", {**content, "pictures": pictures, "slug": _slug,
                                         "models_doc": MODELS_DOC.is_file()})


@lru_cache(maxsize=1)
def _models_html(mtime: float) -> Markup:
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(MODELS_DOC.read_text(encoding="utf-8"))
    for tok in tokens:
        if tok.type == "heading_open":
            # Anchors from the section titles, so that the help can link "§5".
            text = tokens[tokens.index(tok) + 1].content
            tok.attrSet("id", _slug(text))
        for child in tok.children or []:
            if child.type == "image":
                src = str(child.attrGet("src") or "")
                child.attrSet("src", "/help/models/" + src)
            if child.type == "link_open":
                href = str(child.attrGet("href") or "")
                if not re.match(r"^(https?:|#)", href):
                    child.attrSet("href", "#")  # other repository files are not served
    return Markup(md.renderer.render(tokens, md.options, {}))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")


@router.get("/help/models")
def models_page(request: Request, user: PageUser) -> Response:
    if not MODELS_DOC.is_file():
        raise NotFound("the model documentation is not installed")
    return render(request, "help_models.html",
                  {"body": _models_html(MODELS_DOC.stat().st_mtime)})


@router.get("/help/models/figures/{name}")
def models_figure(user: PageUser,
                  name: Annotated[str, PathParam(pattern=r"^[a-z0-9_]+\.(png|svg)$")]
                  ) -> Response:
    path = _FIGURES / name
    if not path.is_file():
        raise NotFound("figure not found")
    return FileResponse(path, headers={"Cache-Control": "private, max-age=3600"})
