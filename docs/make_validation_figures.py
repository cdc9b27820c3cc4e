"""Write the figures of docs/validation.md into ``docs/figures/``.

Run from the repository root::

    .venv/bin/python docs/make_validation_figures.py

``validation_scatter.svg``
    Predicted against measured |R| of the shipped OrthoLoad subjects, with the identity
    line and the unscaled reference pelvis (the chart of the ``/validation`` page).
``validation_landmarks.svg``
    Landmarks of subject H3L in the radiograph frame with l, C, H, z, x and the effective
    attachment point T.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from app.figures.validation import landmarks_svg, scatter_svg  # noqa: E402
from app.importers.orthoload import frontal_points, read_subject  # noqa: E402
from app.services.validation import validate  # noqa: E402

DATA = ROOT / "app" / "reference" / "orthoload"


def main() -> None:
    out = ROOT / "docs" / "figures"
    report = validate(DATA)
    svg = scatter_svg([r.name for r in report.rows], [r.measured_bw for r in report.rows],
                      [r.predicted_bw for r in report.rows],
                      [r.predicted_bw for r in report.reference_rows],
                      title="|R|: reduction model against in-vivo (OLS)")
    (out / "validation_scatter.svg").write_text(svg + "\n")
    subject = read_subject(DATA, "H3L")
    params = {k: v * 1e3 for k, v in subject.radiograph_m.items()}
    (out / "validation_landmarks.svg").write_text(
        landmarks_svg(frontal_points(subject), params,
                      "H3L: CT landmarks → radiograph parameters") + "\n")


if __name__ == "__main__":
    main()
