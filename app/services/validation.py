"""The reduction model (hip-models.md §2) against in-vivo hip forces.

For every subject of an OrthoLoad folder (:mod:`app.importers.orthoload`) the radiograph
parameters come from its CT landmarks, the reduction model predicts |R|/W_B, and the
prediction is compared with the force measured by the instrumented implant. The same is
done for the unscaled reference pelvis (one prediction, R/W_B = 2.348, for everybody),
the baseline any patient-specific geometry has to beat.

:func:`definition_study` recomputes the error with each landmark definition changed one
at a time (the table of docs/validation.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.importers.orthoload import (
    ATTRIBUTION,
    BASELINE,
    CHOSEN,
    Definitions,
    Subject,
    subjects,
)
from hipmodel.force import resultant_force
from hipmodel.muscles import REFERENCE_PELVIS_M

__all__ = ["ANCHORS", "SubjectRow", "Summary", "ValidationReport", "definition_study",
           "report_json", "validate"]

#: Published errors on the ten OrthoLoad subjects (Fischer et al. 2021, J Biomech
#: 110526): mean absolute error of |R| [% body weight].
ANCHORS = {"HipJointForceModel, best static model": 12.6,
           "HipJointForceModel, Iglič model": 16.5}


@dataclass(frozen=True)
class SubjectRow:
    """One subject: its radiograph parameters, the predicted and the measured force.

    Attributes
    ----------
    name, side : str
        Subject (``H1L``) and implant side.
    geometry_mm : dict
        ``l, C, H, z, x`` [mm].
    predicted_bw, measured_bw : float
        |R|/W_B of the reduction model (NaN outside its domain) and of the implant [1].
    """

    name: str
    side: str
    geometry_mm: dict[str, float]
    predicted_bw: float
    measured_bw: float

    @property
    def error_pbw(self) -> float:
        """Predicted − measured [% body weight]."""
        return 100.0 * (self.predicted_bw - self.measured_bw)


@dataclass(frozen=True)
class Summary:
    """Errors of one set of predictions [% body weight]."""

    mae_pbw: float
    rmse_pbw: float
    bias_pbw: float

    @classmethod
    def of(cls, errors_pbw: list[float]) -> Summary:
        """Mean absolute, root-mean-square and mean error of a list of errors."""
        e = np.asarray(errors_pbw, dtype=float)
        if e.size == 0:
            return cls(math.nan, math.nan, math.nan)
        return cls(float(np.mean(np.abs(e))), float(np.sqrt(np.mean(e**2))), float(e.mean()))


@dataclass(frozen=True)
class ValidationReport:
    """Predicted against measured hip force for one folder and activity.

    Attributes
    ----------
    activity : str
        Activity code of the measured force (``OLS``).
    rows, reference_rows : list of SubjectRow
        With the landmark geometry, and with the unscaled reference pelvis.
    summary, reference_summary : Summary
    skipped : list of str
        Subjects without a measurement of the activity.
    definitions : Definitions
    """

    activity: str
    rows: list[SubjectRow]
    reference_rows: list[SubjectRow]
    summary: Summary
    reference_summary: Summary
    skipped: list[str]
    definitions: Definitions


def _predict(g: dict[str, float]) -> float:
    res = resultant_force(g["l"], g["C"], g["H"], g["z"], g["x"], strict=False)
    return float(res.magnitude) if bool(res.valid) else math.nan


def _rows(people: list[Subject], activity: str, definitions: Definitions,
          reference: bool = False) -> list[SubjectRow]:
    out = []
    for p in people:
        g = dict(REFERENCE_PELVIS_M) if reference else p.geometry(definitions)
        measured = float(np.linalg.norm(p.forces_bw[activity]))
        out.append(SubjectRow(p.name, p.side, {k: g[k] * 1e3 for k in "lCHzx"},
                              _predict(g), measured))
    return out


def validate(folder: Path, activity: str = "OLS",
             definitions: Definitions = CHOSEN) -> ValidationReport:
    """Compare the reduction model with the measured forces of every subject.

    Parameters
    ----------
    folder : Path
        OrthoLoad folder (per subject the two landmark files and ``<S>_<activity>.xml``).
    activity : str, optional
        Activity code, default ``OLS`` (one-legged stance, the posture of the model).
    definitions : Definitions, optional
        Landmark definitions, default those of :mod:`app.importers.orthoload`.

    Returns
    -------
    ValidationReport

    Raises
    ------
    OrthoLoadError
        If the folder is missing, unreadable, empty or incomplete.
    """
    people = subjects(folder)
    measured = [p for p in people if activity in p.forces_bw]
    skipped = [p.name for p in people if activity not in p.forces_bw]
    rows = _rows(measured, activity, definitions)
    ref = _rows(measured, activity, definitions, reference=True)
    finite = [r.error_pbw for r in rows if math.isfinite(r.error_pbw)]
    return ValidationReport(activity, rows, ref, Summary.of(finite),
                            Summary.of([r.error_pbw for r in ref]), skipped, definitions)


#: Rows of the definition table: label, definitions.
_STUDY: list[tuple[str, Definitions]] = [
    ("before: landmark GT as the attachment point, CT frame", BASELINE),
    ("only change: trochanter in the femur's own frame", BASELINE.but(femur_frame="femoral")),
    ("only change: z = k·z_ref (trochanter tip ↔ piriformis insertion)",
     BASELINE.but(trochanter_z="scaled")),
    ("only change: x = k·x_ref", BASELINE.but(trochanter_x="scaled")),
    ("only change: H in the anterior pelvic plane", BASELINE.but(pelvis_frame="app")),
    ("chosen: all three trochanter definitions", CHOSEN),
    ("chosen, but H in the anterior pelvic plane", CHOSEN.but(pelvis_frame="app")),
    ("chosen, but trochanter turned into the frontal plane",
     CHOSEN.but(trochanter_rotation="frontal")),
    ("chosen, but x from the landmark GT", CHOSEN.but(trochanter_x="landmark")),
]


def definition_study(folder: Path, activity: str = "OLS") -> list[dict[str, Any]]:
    """Error of the reduction model with each landmark definition changed.

    Returns
    -------
    list of dict
        ``label``, ``mae_pbw``, ``rmse_pbw``, ``bias_pbw``, ``errors_pbw`` (per subject),
        the last entry for the unscaled reference pelvis.
    """
    people = [p for p in subjects(folder) if activity in p.forces_bw]
    out = []
    for label, d in _STUDY:
        errors = [r.error_pbw for r in _rows(people, activity, d)]
        s = Summary.of(errors)
        out.append({"label": label, "mae_pbw": s.mae_pbw, "rmse_pbw": s.rmse_pbw,
                    "bias_pbw": s.bias_pbw, "errors_pbw": errors})
    errors = [r.error_pbw for r in _rows(people, activity, CHOSEN, reference=True)]
    s = Summary.of(errors)
    out.append({"label": "unscaled reference pelvis (R/W_B = 2.348 for everybody)",
                "mae_pbw": s.mae_pbw, "rmse_pbw": s.rmse_pbw, "bias_pbw": s.bias_pbw,
                "errors_pbw": errors})
    return out


def _num(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _row_json(r: SubjectRow) -> dict[str, Any]:
    g = r.geometry_mm
    return {"name": r.name, "side": r.side, "l_mm": g["l"], "c_mm": g["C"], "h_mm": g["H"],
            "z_mm": g["z"], "x_mm": g["x"], "R_bw_predicted": _num(r.predicted_bw),
            "R_bw_measured": r.measured_bw, "error_pbw": _num(r.error_pbw)}


def report_json(report: ValidationReport) -> dict[str, Any]:
    """The JSON of ``hipstress validate --json``.

    Keys: ``activity``, ``subjects`` (``name, side, l_mm, c_mm, h_mm, z_mm, x_mm,
    R_bw_predicted, R_bw_measured, error_pbw``; a prediction outside the model's domain is
    null), ``mae_pbw``, ``rmse_pbw``, ``bias_pbw``, ``reference`` (the same for the
    unscaled reference pelvis), ``skipped``, ``anchors_mae_pbw``, ``definitions``,
    ``attribution``. Errors are predicted − measured in % body weight.
    """
    s, rs = report.summary, report.reference_summary
    return {
        "activity": report.activity,
        "subjects": [_row_json(r) for r in report.rows],
        "mae_pbw": _num(s.mae_pbw), "rmse_pbw": _num(s.rmse_pbw), "bias_pbw": _num(s.bias_pbw),
        "reference": {"subjects": [_row_json(r) for r in report.reference_rows],
                      "mae_pbw": _num(rs.mae_pbw), "rmse_pbw": _num(rs.rmse_pbw),
                      "bias_pbw": _num(rs.bias_pbw)},
        "skipped": report.skipped,
        "anchors_mae_pbw": ANCHORS,
        "definitions": {k: getattr(report.definitions, k)
                        for k in report.definitions.__dataclass_fields__},
        "attribution": ATTRIBUTION,
    }
