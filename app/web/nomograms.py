"""Nomogram pages (docs/nomograms.md) and the Research entry page.

``/research`` links the research tools. ``/research/nomograms`` shows J.1–J.9; with
``?analysis=ID`` (an analysis the user may see) the reading path of that hip is drawn and
the nomogram estimate is shown beside the direct computation. Sliders (static/js/
nomograms.js) query ``/research/nomograms/reading.json`` and redraw the charts of the path
from ``/research/nomograms/{chart}.svg`` with the same query. ``nomograms.pdf`` prints all.
"""

from __future__ import annotations

from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, Query, Request
from fastapi.responses import JSONResponse, Response
from starlette.concurrency import run_in_threadpool

from app.api.deps import PageUser, SessionDep
from app.services import analyses as analyses_service
from app.services import audit
from app.services import nomograms as nomo
from app.services.errors import NotFound
from app.web.render import attachment, error_page, render

__all__ = ["router"]

router = APIRouter(include_in_schema=False)
AnalysisId = Annotated[int | None, Query(ge=1, le=2**31 - 1)]
Num = Annotated[float | None, Query(ge=-1e6, le=1e6)]


def _reading(session: Any, user: Any, analysis: int | None,
             values: dict[str, float | None], rule: str = "interpolated",
             audited: bool = True) -> Any:
    if analysis is not None:
        a = analyses_service.get_analysis_for_user(session, analysis, user)
        if audited:  # the charts show the analysis' measurements: a read of the record
            audit.record_access(session, user=user, action="analysis.read_nomogram",
                                entity="analysis", entity_id=a.id)
        return nomo.reading_from_analysis(a.inputs, rule)
    given = {k: v for k, v in values.items() if v is not None}
    return nomo.reading_from_values(given, None, rule) if given else None


def _both(session: Any, user: Any, analysis: int | None,
          values: dict[str, float | None]) -> dict[str, Any] | None:
    """The reading by our interpolation with the dissertation's nearest rule beside it."""
    rd = _reading(session, user, analysis, values)
    if rd is None:
        return None
    near = _reading(session, user, analysis, values, "nearest", audited=False)  # one read
    return nomo.both_rules_json(rd, near)


@router.get("/research")
def research_index(request: Request, user: PageUser) -> Response:
    """Links to the research tools."""
    return render(request, "research_index.html", {})


def _values(l_mm: Num = None, c_mm: Num = None, h_mm: Num = None, z_mm: Num = None,
            ce_deg: Num = None, r_mm: Num = None, weight_n: Num = None) -> dict[str, Any]:
    return {"l_mm": l_mm, "c_mm": c_mm, "h_mm": h_mm, "z_mm": z_mm, "ce_deg": ce_deg,
            "r_mm": r_mm, "weight_n": weight_n}


@router.get("/research/nomograms")
def nomograms_page(request: Request, user: PageUser, session: SessionDep,
                   analysis: AnalysisId = None) -> Response:
    """The nine charts with the reading of an analysis when one is open, else the
    reading of the sliders' starting point (the worked example of §7), so that the
    table and the charts show a reading on first visit, before a slider moves."""
    try:
        reading = (_both(session, user, analysis, {})
                   or _both(session, user, None, dict(nomo.DEFAULTS)))
    except NotFound:
        return error_page(request, 404, "analysis not found")
    except ValueError as exc:
        return error_page(request, 422, str(exc))
    assert reading is not None  # the starting values always give a reading
    start = {k: reading["inputs"][k] for k in nomo.DEFAULTS}
    # the charts draw the same path: of the analysis, else of the starting values
    chart_query = (urlencode({"analysis": analysis}) if analysis is not None
                   else urlencode({k: f"{v:g}" for k, v in start.items()}))
    errors = nomo.error_table_if_ready(1.0)
    return render(request, "nomograms.html", {"reading": reading, "analysis": analysis,
                                              "sliders": nomo.SLIDERS, "start": start,
                                              "errors": errors, "chart_query": chart_query})


@router.get("/research/nomograms/reading.json")
def nomograms_reading(user: PageUser, session: SessionDep, analysis: AnalysisId = None,
                      l_mm: Num = None, c_mm: Num = None, h_mm: Num = None,
                      z_mm: Num = None, ce_deg: Num = None, r_mm: Num = None,
                      weight_n: Num = None) -> Response:
    """The reading path as JSON (:func:`app.services.nomograms.reading_json`)."""
    values = _values(l_mm, c_mm, h_mm, z_mm, ce_deg, r_mm, weight_n)
    if analysis is None and all(v is None for v in values.values()):
        values = dict(nomo.DEFAULTS)
    try:
        reading = _both(session, user, analysis, values)
    except NotFound:
        return JSONResponse({"error": {"kind": "not_found", "message": "analysis not found"}},
                            404)
    except ValueError as exc:
        return JSONResponse({"error": {"kind": "invalid_input", "message": str(exc)}}, 422)
    return JSONResponse(reading)


@router.get("/research/nomograms/nomograms.pdf")
async def nomograms_pdf(user: PageUser, session: SessionDep,
                        analysis: AnalysisId = None) -> Response:
    """All nine charts as a printable PDF (with the reading path of the analysis)."""
    from app.figures.nomograms import nomograms_pdf as pdf

    rd = _reading(session, user, analysis, {})
    return attachment(await run_in_threadpool(pdf, rd), "application/pdf", "nomograms.pdf")


@router.get("/research/nomograms/{chart}.svg")
async def nomogram_svg(request: Request, chart: str, user: PageUser, session: SessionDep,
                       analysis: AnalysisId = None, l_mm: Num = None, c_mm: Num = None,
                       h_mm: Num = None, z_mm: Num = None, ce_deg: Num = None,
                       r_mm: Num = None, weight_n: Num = None) -> Response:
    """One chart as SVG, with the reading path of the analysis or of the values."""
    from app.figures.nomograms import CHART_IDS, chart_svg

    if chart not in CHART_IDS:
        return error_page(request, 404, "no such chart")
    values = _values(l_mm, c_mm, h_mm, z_mm, ce_deg, r_mm, weight_n)
    try:
        rd = _reading(session, user, analysis, values)
    except NotFound:
        return error_page(request, 404, "analysis not found")
    except ValueError as exc:
        return error_page(request, 422, str(exc))
    svg = await run_in_threadpool(chart_svg, chart, rd)
    return Response(svg, media_type="image/svg+xml")
