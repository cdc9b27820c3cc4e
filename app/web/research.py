"""Research pages: the static-optimisation muscle models (docs/optimisation.md).

``/research/muscles`` solves every criterion of the 9- or 27-muscle model for the
reference pelvis of Daniel (2004) or for a pelvis given by its radiograph parameters
(typed in, or taken from a stored analysis) and shows the hip force of each criterion,
the activation pattern of the muscles, the published values where the specification
quotes them, and one criterion's muscle forces in detail. ``.json`` and ``.csv`` give
the same table as files (the JSON objects are those of ``hipstress optimise --json``).
"""

from __future__ import annotations

import csv
import io
import json
import math
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Depends, Query, Request
from fastapi.responses import Response
from markupsafe import Markup

from app.api.deps import PageUser, SessionDep
from app.models import Analysis, User
from app.schemas.text import SafeText
from app.services import analyses as analyses_service
from app.services import audit
from app.services.research import (
    GEOMETRY_FIELDS,
    MuscleStudy,
    activation_matrix,
    muscle_study,
    result_json,
)
from app.web.pages import HIP_FIELDS, form_fields, parse_number
from app.web.render import attachment, error_page, render
from hipmodel.optimisation import (
    CRITERIA,
    MODELS,
    R_TOLERANCE_BW,
    S_TOLERANCE,
    compare_published,
)

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

#: The pelvis fields of the new-analysis form, in its order.
_PELVIS_FIELDS = [f for f in HIP_FIELDS if f[0] in GEOMETRY_FIELDS]
_LABEL = {name: label for name, _sym, label in _PELVIS_FIELDS}

Text = Annotated[SafeText | None, Query(max_length=40)]
AnalysisId = Annotated[int | None, Query(ge=1, le=2**31 - 1)]


def _pelvis_query(l_mm: Text = None, c_mm: Text = None, h_mm: Text = None,
                  z_mm: Text = None, x_mm: Text = None) -> dict[str, str]:
    """The five pelvis parameters of the query, as typed ('' when absent)."""
    values = {"l_mm": l_mm, "c_mm": c_mm, "h_mm": h_mm, "z_mm": z_mm, "x_mm": x_mm}
    return {k: (v or "").strip() for k, v in values.items()}


PelvisQuery = Annotated[dict[str, str], Depends(_pelvis_query)]


def _parse_pelvis(raw: dict[str, str]) -> tuple[dict[str, float] | None, dict[str, str]]:
    """Geometry [mm] (all five or none: None is the reference pelvis), and messages by
    field."""
    if not any(raw.values()):
        return None, {}
    errors: dict[str, str] = {}
    values: dict[str, float] = {}
    for name in GEOMETRY_FIELDS:
        if not raw[name]:
            errors[name] = (f"{_LABEL[name]} is missing: give all five radiograph "
                            "parameters, or none for the reference pelvis")
            continue
        value, message = parse_number(name, _LABEL[name], raw[name])
        if value is None:
            errors[name] = str(message)
        else:
            values[name] = value
    return (None, errors) if errors else (values, {})


def _study(user: User, session: Any, model: str | None, analysis: int | None,
           raw: dict[str, str]) -> tuple[str, dict[str, str], MuscleStudy | None,
                                         dict[str, str], Analysis | None]:
    """Model, pelvis values (as shown in the form), the study or the messages by field,
    and the analysis the pelvis came from."""
    errors: dict[str, str] = {}
    model = model or "9"
    if model not in MODELS:
        errors["model"] = f"model must be one of {', '.join(MODELS)} (muscles)"
        model = "9"
    source = None
    if analysis is not None:
        source = analyses_service.get_analysis_for_user(session, analysis, user)
        audit.record_access(session, user=user, action="analysis.read_geometry",
                            entity="analysis", entity_id=source.id)
        if not any(raw.values()):
            raw = {f: f"{source.inputs[f]:g}" for f in GEOMETRY_FIELDS}
    geometry, pelvis_errors = _parse_pelvis(raw)
    errors.update(pelvis_errors)
    study = None if errors else muscle_study(model, geometry)
    return model, raw, study, errors, source


def _query(model: str, criterion: str, analysis: int | None, raw: dict[str, str]) -> str:
    q = {"model": model, "criterion": criterion}
    if analysis is not None:
        q["analysis"] = str(analysis)
    q.update({k: v for k, v in raw.items() if v})
    return urlencode(q)


@router.get("/research/muscles")
def muscles_page(request: Request, user: PageUser, session: SessionDep, pelvis: PelvisQuery,
                 model: Text = None, criterion: Text = None,
                 analysis: AnalysisId = None) -> Response:
    """Every optimisation criterion on one muscle model, as a chart and a table."""
    model, raw, study, errors, source = _study(user, session, model, analysis, pelvis)
    criterion = criterion if criterion in CRITERIA else "F1"
    ctx: dict[str, Any] = {
        "model": model, "models": MODELS, "criterion": criterion,
        "criteria": [(cid, c.label) for cid, c in CRITERIA.items()],
        "fields": form_fields(_PELVIS_FIELDS), "values": raw, "errors": errors,
        "study": study, "source": source, "chart": None, "detail": None, "query": "",
        "links": {}, "comparisons": {}, "tolerances": (R_TOLERANCE_BW, S_TOLERANCE),
    }
    if study is not None:
        from app import figures  # matplotlib: loaded by the first page that draws

        rows = study.rows
        index = list(CRITERIA).index(criterion)
        svg = figures.optimisation_svg(
            [r.label for r in rows],
            [r.result.R_bw_magnitude if r.result else math.nan for r in rows],
            activation_matrix(study), study.muscle_names,
            published_R_bw=[r.published[3] if r.published else None for r in rows],
            highlight=index,
            title=f"{model}-muscle model, "
                  f"{'reference pelvis' if study.geometry_mm is None else 'patient pelvis'}")
        ctx["chart"] = Markup(svg[svg.index("<svg"):])  # our own SVG: no XML prolog inline
        ctx["detail"] = rows[index]
        ctx["query"] = _query(model, criterion, analysis, raw)
        ctx["links"] = {r.criterion: _query(model, r.criterion, analysis, raw) for r in rows}
        # Published Tab. 5.1 rows exist only for the reference pelvis (r.published is
        # None otherwise): our value beside it, reproduced or not, and why.
        ctx["comparisons"] = {r.criterion: compare_published(r.result) for r in rows
                              if r.published and r.result is not None}
        ctx["tolerances"] = (R_TOLERANCE_BW, S_TOLERANCE)
    return render(request, "research_muscles.html", ctx, 422 if errors else 200)


def _csv(study: MuscleStudy) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["criterion", "R_x_bw", "R_y_bw", "R_z_bw", "R_bw", "theta_R_deg",
                "synergism_index", "residual_Nm", "global_optimum", "error",
                *(f"F_{n}_N" for n in study.muscle_names)])
    for r in study.rows:
        res = r.result
        if res is None:
            w.writerow([r.criterion, *[""] * 8, r.error, *[""] * len(study.muscle_names)])
            continue
        w.writerow([r.criterion, *(f"{v:.6g}" for v in res.R_bw), f"{res.R_bw_magnitude:.6g}",
                    f"{math.degrees(res.theta_R):.6g}", f"{res.synergism_index:.6g}",
                    f"{res.residual:.3g}", res.global_optimum, "",
                    *(f"{f:.6g}" for f in res.forces)])
    return buf.getvalue()


@router.get("/research/muscles.{fmt}")
def muscles_export(request: Request, fmt: str, user: PageUser, session: SessionDep,
                   pelvis: PelvisQuery, model: Text = None,
                   analysis: AnalysisId = None) -> Response:
    """The whole table as JSON (a list of ``hipstress optimise --json`` objects, failed
    solves as ``{"criterion", "error"}``) or CSV (one row per criterion, the muscle
    forces [N] as columns)."""
    if fmt not in ("json", "csv"):
        return error_page(request, 404, "no such export format (json or csv)")
    model, _, study, errors, _ = _study(user, session, model, analysis, pelvis)
    if study is None:
        return error_page(request, 422, "; ".join(errors.values()))
    name = f"hipstress-muscles-{model}"
    if fmt == "csv":
        return attachment(_csv(study).encode(), "text/csv; charset=utf-8", f"{name}.csv")
    items = [result_json(r.result, reference=study.geometry_mm is None) if r.result else
             {"model": model, "criterion": r.criterion, "error": r.error}
             for r in study.rows]
    body = json.dumps({"model": model, "geometry_mm": study.geometry_mm, "results": items},
                      indent=2, ensure_ascii=False)
    return attachment(body.encode(), "application/json", f"{name}.json")
