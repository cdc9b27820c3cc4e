"""The in-vivo validation page: the reduction model against OrthoLoad hip forces.

``/validation`` reads the OrthoLoad folder shipped with the product (Bergmann 2016 via
the HipJointForceModel project, EUPL-1.2; another folder with the environment variable
``HIPSTRESS_VALIDATION_DIR``), predicts |R|/W_B of every subject from its CT landmarks and
shows it against the measured force (SVG with the identity line), the errors, the same
for the unscaled reference pelvis, every model of the product scored beside a constant
prediction (n, MAE, RMSE, bias, Pearson's r), the verdict in plain words, and what each
landmark definition changes (docs/validation.md).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from markupsafe import Markup

from app.api.deps import PageUser
from app.web.render import error_page, render

__all__ = ["router", "data_dir"]

router = APIRouter(include_in_schema=False)

Activity = Annotated[str, Query(pattern="^(OLS|LW|SU)$")]


def data_dir() -> Path:
    """The OrthoLoad folder of the page."""
    from app.services.validation import shipped_dir

    return shipped_dir()


@router.get("/validation")
def validation_page(request: Request, user: PageUser, activity: Activity = "OLS") -> Response:
    """Predicted against measured hip force of every subject."""
    from app.figures.validation import scatter_svg
    from app.importers.orthoload import ATTRIBUTION, OrthoLoadError
    from app.services.validation import ANCHORS, definition_study, validate, with_scores

    folder = data_dir()
    try:
        report = with_scores(validate(folder, activity, all_models=False), folder, 3.0)
        study = definition_study(folder, activity)
    except OrthoLoadError as exc:
        return error_page(request, 503, f"validation data unavailable: {exc}")
    svg = scatter_svg([r.name for r in report.rows], [r.measured_bw for r in report.rows],
                      [r.predicted_bw for r in report.rows],
                      [r.predicted_bw for r in report.reference_rows],
                      title=f"|R|: reduction model against in-vivo ({activity})")
    ctx: dict[str, Any] = {"report": report, "study": study, "anchors": ANCHORS,
                           "chart": Markup(svg), "attribution": ATTRIBUTION,
                           "activity": activity,
                           "scores": sorted(report.scores,
                                            key=lambda s: (s.kind != "baseline", s.mae_pbw))}
    return render(request, "validation.html", ctx)
