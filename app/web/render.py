"""Template rendering and CSRF protection for the HTML pages."""

from __future__ import annotations

import re
from datetime import datetime, tzinfo
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse, Response
from fastapi.templating import Jinja2Templates
from markupsafe import Markup, escape

from app.core.clock import clinic_zone, fmt_time, zone_label
from app.core.downloads import attachment
from app.core.formatting import fmt_criterion, fmt_quantity
from app.core.security import csrf_matches, new_csrf_token
from app.services.errors import Forbidden
from app.services.passwords import POLICY_HINT
from app.services.readings import current_results, summary

__all__ = ["attachment", "symbol", "typeset", "make_templates", "render", "error_page",
           "csrf_token", "check_csrf"]

_CSRF_KEY = "csrf"
_SUB = re.compile(r"_([A-Za-z0-9]+)")


def symbol(text: str) -> Markup:
    """A formula symbol with subscripts: ``p_max/W_B`` → ``p<sub>max</sub>/W<sub>B</sub>``
    (escaped first, so it is safe for any text)."""
    return Markup(_SUB.sub(r"<sub>\1</sub>", str(escape(text))))


_TYPESET = (("m^-2", "m⁻²"), ("m^-3", "m⁻³"), ("ϑCE", "ϑ_CE"), ("ϑR", "ϑ_R"))
_CRITERIA = {"centre_edge_angle": "Centre-edge angle", "stress_gradient": "Stress gradient",
             "peak_stress": "Peak stress"}


def typeset(text: str) -> Markup:
    """Running text with its symbols typeset: subscripts (``G_p/W_B``, ``ϑCE``),
    superscript units (``m^-2`` → m⁻²) and a true minus before digits."""
    t = str(text)
    for a, b in _TYPESET:
        t = t.replace(a, b)
    t = re.sub(r"(?<![\w.])-(?=\d)", "−", t)
    return symbol(t)


def _summary_of(a: Any) -> dict[str, Any]:
    return summary(current_results(a.inputs, a.results))


def make_templates(directory: str, *, zone: tzinfo | None = None,
                   institution: str | None = None,
                   department: str | None = None) -> Jinja2Templates:
    """The Jinja2 environment of the pages (autoescaping on for ``.html``): times shown
    in ``zone`` (default the process's clinic zone, :mod:`app.core.clock`) and reports
    headed by ``institution`` and ``department``."""
    shown = zone or clinic_zone()
    t = Jinja2Templates(directory=directory)

    def localtime(value: datetime | None, seconds: bool = False, time_only: bool = False,
                  date_only: bool = False) -> str:
        return fmt_time(value, seconds=seconds, time_only=time_only, date_only=date_only,
                        zone=shown)

    t.env.filters["localtime"] = localtime
    t.env.globals["zone_name"] = zone_label(shown)
    t.env.globals["institution"] = institution
    t.env.globals["department"] = department
    t.env.globals["csrf_token"] = csrf_token
    t.env.globals["summary_of"] = _summary_of
    t.env.globals["password_policy"] = POLICY_HINT
    t.env.filters["symbol"] = symbol
    t.env.filters["typeset"] = typeset
    t.env.filters["q"] = lambda value, key: fmt_quantity(key, value)
    t.env.filters["criterion_value"] = fmt_criterion
    t.env.filters["criterion_name"] = lambda name: _CRITERIA.get(name, name)
    t.env.trim_blocks = True
    t.env.lstrip_blocks = True
    return t


def csrf_token(request: Request) -> str:
    """This session's CSRF token (created on first use)."""
    tok = request.session.get(_CSRF_KEY)
    if not isinstance(tok, str):
        tok = new_csrf_token()
        request.session[_CSRF_KEY] = tok
    return tok


def check_csrf(request: Request, given: str | None) -> None:
    """Refuse a form post whose token does not match the session's (403)."""
    if not csrf_matches(request.session.get(_CSRF_KEY), given):
        raise Forbidden("the form has expired or was not sent by this site; "
                        "reload the page and try again")


def render(request: Request, name: str, context: dict[str, Any] | None = None,
           status_code: int = 200) -> Response:
    """Render a page; ``user`` and ``request`` are always available to templates."""
    ctx = dict(context or {})
    ctx.setdefault("user", getattr(request.state, "page_user", None))
    templates: Jinja2Templates = request.app.state.templates
    return templates.TemplateResponse(request, name, ctx, status_code=status_code)


def error_page(request: Request, status_code: int, message: str) -> Response:
    """An error page with a message (no stack traces, no patient data)."""
    titles = {403: "Not allowed", 404: "Not found", 405: "Not allowed", 409: "Conflict",
              422: "Invalid input"}
    try:
        return render(request, "error.html", {"status_code": status_code,
                                              "title": titles.get(status_code, "Error"),
                                              "message": message}, status_code)
    except Exception:  # template trouble must not turn a 404 into a 500
        return HTMLResponse(f"<h1>{status_code}</h1>", status_code=status_code)
