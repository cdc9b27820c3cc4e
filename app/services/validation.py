"""The hip-force models against in-vivo hip forces.

For every subject of an OrthoLoad folder (:mod:`app.importers.orthoload`) the radiograph
parameters come from its CT landmarks, the reduction model predicts |R|/W_B, and the
prediction is compared with the force measured by the instrumented implant. The same is
done for the unscaled reference pelvis (one prediction, R/W_B = 2.348, for everybody),
the baseline any patient-specific geometry has to beat. Every other model of the product
and the leave-one-out constant are scored alongside (:mod:`app.services.validation_models`).

:func:`definition_study` recomputes the error with each landmark definition changed one
at a time (the table of docs/validation.md).
"""

from __future__ import annotations

import functools
import math
import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from app.core.resources import reference_dir
from app.importers.orthoload import (
    ATTRIBUTION,
    BASELINE,
    CHOSEN,
    Definitions,
    Subject,
    subjects,
)
from app.services.validation_models import (
    PEER_MAE_PBW,
    ModelScore,
    score_models,
    scores_json,
    verdict,
)
from hipmodel.force import resultant_force
from hipmodel.muscles import REFERENCE_PELVIS_M

__all__ = ["ANCHORS", "SubjectRow", "Summary", "ValidationReport", "definition_study",
           "report_json", "shipped_dir", "validate", "with_scores"]

#: Published errors on the ten OrthoLoad subjects (Fischer et al. 2021, J Biomech
#: 110526): mean absolute error of |R| [% body weight].
ANCHORS = PEER_MAE_PBW


def shipped_dir() -> Path:
    """The OrthoLoad folder shipped with the product (``HIPSTRESS_VALIDATION_DIR``
    names another one)."""
    env = os.environ.get("HIPSTRESS_VALIDATION_DIR")
    if env:
        return Path(env)
    return reference_dir("orthoload")  # package data, found without a source checkout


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
    scores : list of ModelScore
        Every model and baseline scored on the same subjects (empty unless asked for).
    """

    activity: str
    rows: list[SubjectRow]
    reference_rows: list[SubjectRow]
    summary: Summary
    reference_summary: Summary
    skipped: list[str]
    definitions: Definitions
    scores: list[ModelScore] = field(default_factory=list)

    @property
    def excluded(self) -> list[dict[str, str]]:
        """Subjects left out of the reduction model's score, with the reason."""
        out = [{"name": s, "reason": f"no measurement of {self.activity}"}
               for s in self.skipped]
        out += [{"name": r.name, "reason": "outside the reduction model's domain (a "
                 "negative muscle-group tension or a singular system)"}
                for r in self.rows if not math.isfinite(r.predicted_bw)]
        return out

    @property
    def n(self) -> int:
        """Subjects that entered the reduction model's score."""
        return sum(math.isfinite(r.predicted_bw) for r in self.rows)

    @property
    def verdict(self) -> dict[str, Any]:
        """:func:`app.services.validation_models.verdict` of :attr:`scores`."""
        return verdict(self.scores)

    def score(self, key: str) -> ModelScore | None:
        """The score of one model or baseline by key (``reduction``, ``so27:F1`` …)."""
        return next((s for s in self.scores if s.key == key), None)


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


def validate(folder: Path, activity: str = "OLS", definitions: Definitions = CHOSEN, *,
             all_models: bool = True, train: Path | None = None) -> ValidationReport:
    """Compare the reduction model with the measured forces of every subject.

    Parameters
    ----------
    folder : Path
        OrthoLoad folder (per subject the two landmark files and ``<S>_<activity>.xml``).
    activity : str, optional
        Activity code, default ``OLS`` (one-legged stance, the posture of the model).
    definitions : Definitions, optional
        Landmark definitions, default those of :mod:`app.importers.orthoload`.
    all_models : bool, optional
        Also score every static-optimisation criterion on both muscle models and the
        baselines (:attr:`ValidationReport.scores`; seconds, cached per folder).
    train : Path, optional
        Another OrthoLoad folder whose mean measured force becomes the baseline
        "constant from the training subjects" (e.g. the shipped subjects when
        ``folder`` holds held-back ones).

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
    scores: list[ModelScore] = []
    if all_models:
        train_mean = None
        if train is not None and Path(train).resolve() != Path(folder).resolve():
            train_mean = _mean_measured(Path(train), activity)
        scores = list(_cached_scores(_signature(Path(folder)), activity, definitions,
                                     train_mean))
    return ValidationReport(activity, rows, ref, Summary.of(finite),
                            Summary.of([r.error_pbw for r in ref]), skipped, definitions,
                            scores)


def _signature(folder: Path) -> tuple[str, tuple[tuple[str, int, int], ...]]:
    """The folder and its files' sizes and modification times: a changed file is
    scored afresh."""
    folder = folder.resolve()
    files = sorted(folder.glob("*_*.*"))
    return str(folder), tuple((f.name, f.stat().st_size, f.stat().st_mtime_ns)
                              for f in files)


@functools.lru_cache(maxsize=8)
def _cached_scores(signature: tuple[str, tuple[tuple[str, int, int], ...]], activity: str,
                   definitions: Definitions, train_mean: float | None
                   ) -> tuple[ModelScore, ...]:
    # The 27-muscle criteria take seconds per subject: one scoring per folder state.
    people = subjects(Path(signature[0]))
    return tuple(score_models(people, activity, definitions, train_mean_bw=train_mean))


_scoring = ThreadPoolExecutor(max_workers=1, thread_name_prefix="validation-scores")
_scoring_lock = threading.Lock()
_scoring_jobs: dict[tuple[object, ...], Future[tuple[ModelScore, ...]]] = {}


def with_scores(report: ValidationReport, folder: Path, wait_s: float) -> ValidationReport:
    """``report`` with every model scored, waiting at most ``wait_s`` [s] for it.

    For a page: the scoring runs once per folder state in a worker thread, so a slow first
    scoring (the 27-muscle criteria, seconds per subject) does not hold the request; until
    it is done the report comes back without :attr:`ValidationReport.scores`.
    """
    key = (_signature(Path(folder)), report.activity, report.definitions, None)
    with _scoring_lock:
        job = _scoring_jobs.get(key)
        if job is None:
            if len(_scoring_jobs) > 16:  # folder states seen: a few at most
                _scoring_jobs.clear()
            job = _scoring_jobs[key] = _scoring.submit(_cached_scores, *key)
    try:
        return replace(report, scores=list(job.result(timeout=wait_s)))
    except FutureTimeout:
        return report


def _mean_measured(folder: Path, activity: str) -> float | None:
    forces = [float(np.linalg.norm(p.forces_bw[activity])) for p in subjects(folder)
              if activity in p.forces_bw]
    return float(np.mean(forces)) if forces else None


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
    null), ``n`` (subjects in the reduction model's score), ``excluded`` (``name,
    reason``), ``mae_pbw``, ``rmse_pbw``, ``bias_pbw``, ``correlation`` (``r``, ``p``),
    ``reference`` (the same for the unscaled reference pelvis), ``baselines`` (key →
    score), ``models`` (every model and baseline,
    :func:`app.services.validation_models.scores_json`), ``verdict``, ``skipped``,
    ``anchors_mae_pbw``, ``definitions``, ``attribution``. Errors are predicted − measured
    in % body weight.
    """
    s, rs = report.summary, report.reference_summary
    models = scores_json(report.scores)
    reduction = next((m for m in models if m["key"] == "reduction"), None)
    return {
        "activity": report.activity,
        "subjects": [_row_json(r) for r in report.rows],
        "n": report.n,
        "excluded": report.excluded,
        "mae_pbw": _num(s.mae_pbw), "rmse_pbw": _num(s.rmse_pbw), "bias_pbw": _num(s.bias_pbw),
        "correlation": reduction["correlation"] if reduction else None,
        "baselines": {m["key"].split(":", 1)[1]: m for m in models if m["kind"] == "baseline"},
        "models": models,
        "verdict": report.verdict if report.scores else None,
        "reference": {"subjects": [_row_json(r) for r in report.reference_rows],
                      "mae_pbw": _num(rs.mae_pbw), "rmse_pbw": _num(rs.rmse_pbw),
                      "bias_pbw": _num(rs.bias_pbw)},
        "skipped": report.skipped,
        "anchors_mae_pbw": ANCHORS,
        "definitions": {k: getattr(report.definitions, k)
                        for k in report.definitions.__dataclass_fields__},
        "attribution": ATTRIBUTION,
    }
