"""The activity page (docs/activity.md): upload a measured hip force series (CSV, docs/
activity.md) or use the shipped synthetic example; results per sample for a normal and a
dysplastic orientation side by side, maxima, the chart over the cycle and the stress map
at a chosen sample, and the 3D animation (``/viewer/activities/{token}``: the computed
series is kept for its author, app.services.activity_store).
``/research/activity/example.csv`` is the synthetic example."""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response
from markupsafe import Markup
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from app.api.deps import PageUser
from app.core.numbers import whole_number
from app.core.uploads import read_text_upload
from app.web.render import attachment, check_csrf, render

__all__ = ["router"]

router = APIRouter(include_in_schema=False)
log = logging.getLogger(__name__)
_DEFAULTS = {"beta_normal": 49.4, "beta_dysplastic": 10.0, "gamma": 70.3, "r_mm": 27.0}
_LIMITS = {"beta_normal": (-90.0, 90.0), "beta_dysplastic": (-90.0, 90.0),
           "gamma": (-180.0, 180.0), "r_mm": (15.0, 40.0)}


@router.get("/research/activity")
def activity_page(request: Request, user: PageUser) -> Response:
    """The upload form."""
    return render(request, "activity.html", {"settings": _DEFAULTS, "out": None})


@router.get("/research/activity/example.csv")
def activity_example(user: PageUser) -> Response:
    """The synthetic example series (made by our own code, not measured)."""
    from app.services.activity import synthetic_csv

    return attachment(synthetic_csv().encode("utf-8"), "text/csv", "synthetic_walking.csv")


def _settings(fields: dict[str, str]) -> tuple[dict[str, float], list[str]]:
    out, errors = {}, []
    for k, d in _DEFAULTS.items():
        raw = (fields.get(k) or "").strip()
        try:
            v = float(raw) if raw else d
        except ValueError:
            v = math.nan
        lo, hi = _LIMITS[k]
        if not lo <= v <= hi:
            errors.append(f"{k} must be a number in {lo:g} … {hi:g}")
            v = d
        out[k] = v
    return out, errors


def _compute(text: str, s: dict[str, float], at: int | None,
             keep: Callable[..., str] | None = None) -> dict[str, Any]:
    from app.figures.activity import cycle_svg, map_svg
    from app.services.activity import parse_csv, result_json
    from hipmodel.activity import activity_stress

    t, F, tcol = parse_csv(text)
    res = activity_stress(t, F, beta_normal=math.radians(s["beta_normal"]),
                          beta_dysplastic=math.radians(s["beta_dysplastic"]),
                          gamma=math.radians(s["gamma"]), r=s["r_mm"] / 1000)
    out = result_json(res, beta_normal_deg=s["beta_normal"],
                      beta_dysplastic_deg=s["beta_dysplastic"], gamma_deg=s["gamma"],
                      r_mm=s["r_mm"], time_column=tcol)
    m = out["maxima"]["normal_pmax_bw"] or out["maxima"]["R_bw"] or {"index": 0}
    i = at if at is not None and 0 <= at < len(t) else int(m["index"])
    out["chart"] = Markup(cycle_svg(res, tcol))
    out["map"] = Markup(map_svg(res, i))
    out["map_index"] = i
    out["animation"] = None
    if keep is not None:
        # Kept for the 3D animation (app.services.activity_store): the samples as read
        # and the settings; the viewer recomputes the same numbers from them.
        try:
            out["animation"] = keep(
                t=t, F_pbw=F, time_column=tcol, beta_normal_deg=s["beta_normal"],
                beta_dysplastic_deg=s["beta_dysplastic"], gamma_deg=s["gamma"],
                r_mm=s["r_mm"])
        except OSError:
            log.exception("activity not kept for the 3D viewer")
    return out


@router.post("/research/activity")
async def activity_run(request: Request, user: PageUser) -> Response:
    """Compute the uploaded series (or the example); 422 with the form when unreadable."""
    from app.services.activity import MAX_UPLOAD_BYTES, ActivityFormatError, synthetic_csv
    from app.services.activity_store import keep_activity

    form = await request.form(max_files=1, max_fields=12)
    fields = {k: v for k, v in form.items() if isinstance(v, str)}
    check_csrf(request, fields.get("csrf_token"))
    settings, errors = _settings(fields)
    upload = form.get("file")
    text, name = None, ""
    # The example button, else a newly chosen file, else the series of the previous
    # submission (hidden "text": recomputed with other angles or at another sample).
    has_file = isinstance(upload, UploadFile) and bool(upload.filename)
    if fields.get("example"):
        text, name = synthetic_csv(), "synthetic example"
    elif fields.get("text") and not has_file:
        text, name = fields["text"], (fields.get("source") or "previous series")[:200]
    elif isinstance(upload, UploadFile) and upload.filename:
        name = upload.filename
        text, problem = await read_text_upload(upload, MAX_UPLOAD_BYTES)
        errors += [problem] if problem else []
    else:
        errors.append("choose a CSV file or use the synthetic example")
    await form.close()
    at_raw = (fields.get("at") or "").strip()
    at = whole_number(at_raw)
    ctx: dict[str, Any] = {"settings": settings, "out": None, "name": name, "errors": errors,
                           "text": text if text and len(text) < 200_000 else None}
    if text is not None and not errors:
        try:
            keep = functools.partial(keep_activity, Path(request.app.state.settings.data_dir),
                                     user_id=user.id, name=name)
            ctx["out"] = await run_in_threadpool(_compute, text, settings, at, keep)
        except ActivityFormatError as exc:
            errors.append(f"{name}: {exc}")
    return render(request, "activity.html", ctx, 422 if errors else 200)
