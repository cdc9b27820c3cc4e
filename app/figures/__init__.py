"""Figures of an analysis: one plotting package for the result page, the report and docs.

Every function is a pure function of the stored ``inputs`` (the :class:`HipInputs` or
:class:`ForceInputs` dict, clinician's units) and ``results`` (the JSON contract of
:func:`app.services.compute.compute`), so the web page, the printed/PDF report, the
model documentation and batch studies draw the same picture from the same record.

Drawing conventions (the same in every figure):

- seen from the front of the patient, as on an AP radiograph of a right hip: **lateral on
  the left, medial on the right, superior at the top**; the top view looks down from
  above with lateral on the left and medial on the right, which puts posterior at the
  top and anterior at the bottom (a true view from above, not a mirror image);
- model frame of ``hipmodel`` (x down, y posterior, z medial): screen right = +z,
  screen down = +x in the frontal plane;
- stresses normalised to body weight, p/W_B [m⁻²], or in MPa when the weight is known;
  the zero-stress part of the sphere is neutral grey and the necrotic cap is hatched.

The stress field is the one of :func:`hipmodel.stress.stress_field` (the same function
the 3D viewer colours its mesh with), evaluated on points of the unit sphere.
"""

from app.figures.charts import (
    ce_sweep_figure,
    gradient_sweep_figure,
    optimisation_figure,
    optimisation_svg,
)
from app.figures.common import (
    CAP_COLOUR,
    COLORMAP,
    ZERO_STRESS_COLOUR,
    figure_bytes,
    png_data_uri,
    svg_data_uri,
)
from app.figures.frontal import frontal_section_svg
from app.figures.maps import project_to_view, stress_map_figure, stress_map_png, stress_map_svg

__all__ = [
    "COLORMAP",
    "ZERO_STRESS_COLOUR",
    "CAP_COLOUR",
    "frontal_section_svg",
    "stress_map_figure",
    "stress_map_png",
    "stress_map_svg",
    "project_to_view",
    "png_data_uri",
    "svg_data_uri",
    "ce_sweep_figure",
    "gradient_sweep_figure",
    "figure_bytes",
    "optimisation_figure",
    "optimisation_svg",
]
