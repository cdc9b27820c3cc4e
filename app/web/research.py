"""Research pages: the static-optimisation muscle models (hip-models.md §6).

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

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from markupsafe import Markup

from app.api.deps import PageUser, SessionDep
from app.cli.optimise import result_json
from app.services import analyses as analyses_service
from app.services import audit
from app.services.research import GEOMETRY_FIELDS, MuscleStudy, activation_matrix, muscle_study
from app.web.render import attachment, render
from hipmodel.optimisation import CRITERIA, MODELS
from hipmodel.validation import PARAMETERS, InputRangeError

__all__ = ["router"]

router = APIRouter(include_in_schema=False)

_LABELS = {"l_mm": ("l", "Interhip distance"), "c_mm": ("C", "Pelvic width"),
           "h_mm": ("H", "Pelvic height"), "z_mm": ("z", "Greater trochanter, horizontal"),
           "x_mm": ("x", "Greater trochanter, vertical")}

Text = Annotated[str | None, Query(max_length=40)]
AnalysisId = Annotated[int | None, Query(ge=1, le=2**31 - 1)]


def _fields() -> list[dict[str, Any]]:
    out = []
    for name in GEOMETRY_FIELDS:
        p = PARAMETERS[name]
        sym, label = _LABELS[name]
        out.append({"name": name, "symbol": sym, "label": label, "unit": p.unit,
                    "min": p.minimum, "max": p.maximum,
                    "hint": f"{p.minimum:g} to {p.maximum:g} {p.unit}"})
    return out


def _parse_geometry(raw: dict[str, str]) -> tuple[dict[str, float] | None,
                                                          dict[str, str]]:
    """Geometry [mm] from the query (all five or none), and messages by field."""
    given = {k: v.strip() for k, v in raw.items()}
    if not any(given.values()):
        return None, {}
    errors: dict[str, str] = {}
    values: dict[str, float] = {}
    for name in GEOMETRY_FIELDS:
        p = PARAMETERS[name]
        text = given[name]
        if not text:
            errors[name] = (f"{name} ({p.label}) is missing: give all five radiograph "
                            f"parameters, or none for the reference pelvis")
            continue
        try:
            v = float(text.replace(",", "."))
        except ValueError:
            errors[name] = f"{name} ({p.label}) must be a number in {p.unit}"
            continue
        if not math.isfinite(v) or not p.minimum <= v <= p.maximum:
            errors[name] = p.message(v)
            continue
        values[name] = v
    return (None, errors) if errors else (values, {})


def _study_from_request(
    request: Request, user: Any, session: Any, model: str | None, analysis: int | None,
    geometry_raw: dict[str, str],
) -> tuple[str, dict[str, str], MuscleStudy | None, dict[str, str], Any]:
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
        if any(source.inputs.get(f) is None for f in GEOMETRY_FIELDS):
            errors["analysis"] = (f"analysis #{source.id} was computed from a given force: "
                                  "it has no radiograph parameters to scale the muscle model")
        elif not any(v.strip() for v in geometry_raw.values()):
            geometry_raw = {f: f"{source.inputs[f]:g}" for f in GEOMETRY_FIELDS}
    geometry, geo_errors = _parse_geometry(geometry_raw)
    errors.update(geo_errors)
    study = None
    if not errors:
        try:
            study = muscle_study(model, geometry)
        except InputRangeError as exc:  # defensive: ranges are checked above
            errors[exc.field] = str(exc)
    return model, geometry_raw, study, errors, source


@router.get("/research/muscles")
def muscles_page(
    request: Request, user: PageUser, session: SessionDep,
    model: Text = None, criterion: Text = None, analysis: AnalysisId = None,
    l_mm: Text = None, c_mm: Text = None, h_mm: Text = None, z_mm: Text = None,
    x_mm: Text = None,
) -> Response:
    """Every optimisation criterion on one muscle model, as a chart and a table."""
    raw = {"l_mm": l_mm or "", "c_mm": c_mm or "", "h_mm": h_mm or "", "z_mm": z_mm or "",
           "x_mm": x_mm or ""}
    model, raw, study, errors, source = _study_from_request(
        request, user, session, model, analysis, raw)
    criterion = criterion if criterion in CRITERIA else "F1"
    ctx: dict[str, Any] = {
        "model": model, "models": MODELS, "criterion": criterion,
        "criteria": [(cid, c.label) for cid, c in CRITERIA.items()],
        "fields": _fields(), "values": raw, "errors": errors, "study": study,
        "source": source, "chart": None, "detail": None, "query": "", "links": {},
    }
    if study is not None:
        from app import figures

        rows = study.rows
        index = next(i for i, r in enumerate(rows) if r.criterion == criterion)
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
    return render(request, "research_muscles.html", ctx, 422 if errors else 200)


def _query(model: str, criterion: str, analysis: int | None,
           raw: dict[str, str]) -> str:
    from urllib.parse import urlencode

    q: dict[str, str] = {"model": model, "criterion": criterion}
    if analysis is not None:
        q["analysis"] = str(analysis)
    q.update({k: v for k, v in raw.items() if v})
    return urlencode(q)


@router.get("/research/muscles.{fmt}")
def muscles_export(
    request: Request, fmt: str, user: PageUser, session: SessionDep,
    model: Text = None, analysis: AnalysisId = None,
    l_mm: Text = None, c_mm: Text = None, h_mm: Text = None, z_mm: Text = None,
    x_mm: Text = None,
) -> Response:
    """The whole table as JSON (a list of ``hipstress optimise --json`` objects, failed
    solves as ``{"criterion", "error"}``) or CSV (one row per criterion, the muscle
    forces [N] as columns)."""
    from app.web.render import error_page

    if fmt not in ("json", "csv"):
        return error_page(request, 404, "no such export format (json or csv)")
    raw = {"l_mm": l_mm or "", "c_mm": c_mm or "", "h_mm": h_mm or "", "z_mm": z_mm or "",
           "x_mm": x_mm or ""}
    model, raw, study, errors, _ = _study_from_request(
        request, user, session, model, analysis, raw)
    if study is None:
        return error_page(request, 422, "; ".join(errors.values()))
    name = f"hipstress-muscles-{model}"
    if fmt == "json":
        items = [result_json(r.result) if r.result else
                 {"model": model, "criterion": r.criterion, "error": r.error}
                 for r in study.rows]
        body = json.dumps({"model": model, "geometry_mm": study.geometry_mm,
                           "results": items}, indent=2, ensure_ascii=False)
        return attachment(body.encode(), "application/json", f"{name}.json")
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["criterion", "R_x_bw", "R_y_bw", "R_z_bw", "R_bw", "theta_R_deg",
                "synergism_index", "residual_Nm", "global_optimum", "error",
                *(f"F_{n}_N" for n in study.muscle_names)])
    for r in study.rows:
        res = r.result
        if res is None:
            w.writerow([r.criterion, "", "", "", "", "", "", "", "", r.error,
                        *([""] * len(study.muscle_names))])
            continue
        w.writerow([r.criterion, *(f"{v:.6g}" for v in res.R_bw), f"{res.R_bw_magnitude:.6g}",
                    f"{math.degrees(res.theta_R):.6g}", f"{res.synergism_index:.6g}",
                    f"{res.residual:.3g}", res.global_optimum, "",
                    *(f"{f:.6g}" for f in res.forces)])
    return attachment(buf.getvalue().encode(), "text/csv; charset=utf-8", f"{name}.csv")
