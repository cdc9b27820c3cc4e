"""The physiognomic cup page (docs/cup.md): a cup with a fixed non-weight-bearing
hole (size and position in the acetabular frame) against the intact cup, for one force
typed in or for an activity uploaded as CSV (the activity format, docs/activity.md) or the
shipped synthetic example. Results: intact vs with the hole in a table, and the two stress
maps side by side; over an activity also p_max over the cycle and the table per sample."""

from __future__ import annotations

import math
from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import Response
from markupsafe import Markup
from pydantic import ValidationError
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from app.api.deps import PageUser
from app.core.numbers import whole_number
from app.core.uploads import read_text_upload
from app.services.cup import DEFAULTS
from app.web.render import check_csrf, render

__all__ = ["router"]

router = APIRouter(include_in_schema=False)
#: Form field → default (the cup's defaults, docs/cup.md).
_FIELDS = {"hole_size": DEFAULTS.hole_size_deg, "hole_theta": DEFAULTS.hole_theta_deg,
           "hole_phi": DEFAULTS.hole_phi_deg, "beta": DEFAULTS.beta_deg,
           "gamma": DEFAULTS.gamma_deg, "r_mm": DEFAULTS.r_mm}
_FORCE = ("fx", "fy", "fz")
#: A walking-like force of 240 % BW (down, 12° lateral) typed in by default.
_EXAMPLE_FORCE = {"fx": "-49.9", "fy": "0", "fz": "-234.8"}


def _form(values: dict[str, Any], force: dict[str, str]) -> dict[str, Any]:
    return {"values": values, "force": force}


@router.get("/research/cup")
def cup_page(request: Request, user: PageUser) -> Response:
    """The form, with the default medial hole and a walking-like force."""
    return render(request, "cup.html", {**_form(dict(_FIELDS), dict(_EXAMPLE_FORCE)),
                                        "out": None})


def _number(raw: str, default: float | None) -> float | None:
    raw = (raw or "").strip()
    if not raw:
        return default
    try:
        v = float(raw.replace(",", "."))
    except ValueError:
        return math.nan
    return v


def _messages(exc: ValidationError) -> list[str]:
    """The validation messages (they name field, unit and range) without pydantic's
    prefix; a value that is not a number (NaN from the form) says so."""
    out = []
    for e in exc.errors():
        msg = str(e.get("msg", "")).removeprefix("Value error, ")
        out.append(msg)
    return out


def _geometry(fields: dict[str, str]) -> tuple[Any, dict[str, Any], list[str]]:
    """The cup validated by :class:`app.schemas.cup.CupGeometry` (same messages as the
    API, naming field, unit and range)."""
    from app.schemas.cup import CupGeometry

    values = {k: _number(fields.get(k, ""), d) for k, d in _FIELDS.items()}
    data = {"hole": {"size_deg": values["hole_size"], "theta_deg": values["hole_theta"],
                     "phi_deg": values["hole_phi"]},
            "beta_deg": values["beta"], "gamma_deg": values["gamma"], "r_mm": values["r_mm"]}
    try:
        return CupGeometry.model_validate(data).settings(), values, []
    except ValidationError as exc:
        msgs = _messages(exc)
        return None, values, msgs


def _force(fields: dict[str, str]) -> tuple[list[float] | None, dict[str, str], list[str]]:
    from app.schemas.cup import CupInputs

    raw = {k: (fields.get(k) or "").strip() for k in _FORCE}
    if not any(raw.values()):
        return None, raw, []
    vals = [_number(raw[k], None) for k in _FORCE]
    if any(v is None for v in vals):
        return None, raw, ["give all three force components Fx, Fy, Fz [% BW], or none"]
    try:
        inp = CupInputs.model_validate({"force_pbw": vals})
    except ValidationError as exc:
        return None, raw, _messages(exc)
    return inp.force_pbw, raw, []


def _compute_force(F: list[float], settings: Any) -> dict[str, Any]:
    from app.figures.cup import maps_svg
    from app.services.cup import compute_force

    res, out = compute_force(F, settings)
    out["map"] = Markup(maps_svg(res, 0, settings.hole().size))
    out["map_index"] = 0
    return out


def _compute_activity(text: str, settings: Any, at: int | None) -> dict[str, Any]:
    from app.figures.cup import cycle_svg, maps_svg
    from app.services.activity import parse_csv
    from app.services.cup import compute_activity

    t, F, tcol = parse_csv(text)
    res, out = compute_activity(t, F, settings, tcol)
    m = (out["maxima"]["with_hole_pmax_bw"] or out["maxima"]["intact_pmax_bw"]
         or {"index": 0})
    i = at if at is not None and 0 <= at < len(t) else int(m["index"])
    out["chart"] = Markup(cycle_svg(res, t, tcol))
    out["map"] = Markup(maps_svg(res, i, settings.hole().size))
    out["map_index"] = i
    out["at"] = out["samples"][i]
    return out


@router.post("/research/cup")
async def cup_run(request: Request, user: PageUser) -> Response:
    """Compute one force or the uploaded series (or the example); 422 with the form and
    the reason when an input is out of range or the case outside the model's validity."""
    from app.services.activity import MAX_UPLOAD_BYTES, ActivityFormatError, synthetic_csv
    from hipmodel.validation import InputRangeError, ModelDomainError

    form = await request.form(max_files=1, max_fields=16)
    fields = {k: v for k, v in form.items() if isinstance(v, str)}
    check_csrf(request, fields.get("csrf_token"))
    settings, values, errors = _geometry(fields)
    mode = fields.get("mode") or ""
    upload = form.get("file")
    has_file = isinstance(upload, UploadFile) and bool(upload.filename)
    if fields.get("example"):
        mode = "example"
    elif not mode:  # no button named (a script): a file or text means the activity
        mode = "activity" if has_file or fields.get("text") else "force"
    force, force_raw, ferr = _force(fields)
    text, name = None, ""
    if mode == "force":
        errors += ferr
        if force is None and not ferr:
            errors.append("type a force (Fx, Fy, Fz in % BW), choose a CSV file or use the "
                          "synthetic example")
    elif mode == "example":
        text, name = synthetic_csv(), "synthetic example"
    elif has_file and isinstance(upload, UploadFile):
        name = upload.filename or ""
        text, problem = await read_text_upload(upload, MAX_UPLOAD_BYTES)
        errors += [problem] if problem else []
    elif fields.get("text"):
        text, name = fields["text"], "the series"
    else:
        errors.append("choose a CSV file or use the synthetic example")
    await form.close()
    at_raw = (fields.get("at") or "").strip()
    at = whole_number(at_raw)
    ctx: dict[str, Any] = {**_form(values, force_raw), "out": None, "name": name,
                           "errors": errors, "refused": None,
                           "text": text if text and len(text) < 200_000 else None}
    if not errors and settings is not None:
        try:
            if text is not None:
                ctx["out"] = await run_in_threadpool(_compute_activity, text, settings, at)
            elif mode == "force" and force is not None:
                ctx["out"] = await run_in_threadpool(_compute_force, force, settings)
                ctx["name"] = "one force"
        except ActivityFormatError as exc:
            errors.append(f"{name}: {exc}")
        except ModelDomainError as exc:
            ctx["refused"] = {"reason": exc.reason, "message": str(exc)}
        except (InputRangeError, ValueError) as exc:
            errors.append(str(exc))
    status = 422 if errors or ctx["refused"] else 200
    return render(request, "cup.html", ctx, status)
