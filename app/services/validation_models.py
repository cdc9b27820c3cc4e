"""Every hip-force model of the product against in-vivo forces, with honest baselines.

One table, every model scored the same way on the same subjects: the reduction model
(docs/models.md §2), each static-optimisation criterion on the 9- and the 27-muscle model
(docs/optimisation.md) at the subject's radiograph geometry, and two predictors that know
nothing of the patient:

* **constant (leave-one-out)**: for each subject the mean measured |R| of the *other*
  subjects of the same folder — what a clinician would guess from the cohort alone;
* **unscaled reference pelvis**: the reduction model with the reference geometry,
  R/W_B = 2.348 for everybody;
* optionally a **constant from a training folder** (the shipped subjects' mean) when the
  folder scored is another one, e.g. held-back subjects.

A subject enters a model's score only when that model gives a finite prediction; every
subject left out is listed with its reason, and ``n`` says how many entered. For each
score: mean absolute error, root-mean-square error and bias (predicted − measured) in %
body weight, and Pearson's r between predicted and measured with its two-sided p
(:func:`scipy.stats.pearsonr`), where defined (n ≥ 3, neither side constant).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from app.importers.orthoload import CHOSEN, Definitions, Subject
from hipmodel.force import resultant_force
from hipmodel.muscles import REFERENCE_PELVIS_M
from hipmodel.optimisation import (
    CRITERIA,
    MODELS,
    OptimisationError,
    PatientGeometry,
    equilibrium_problem,
    optimise,
)
from hipmodel.validation import InputRangeError

__all__ = ["PEER_MAE_PBW", "ModelScore", "score_models", "scores_json", "verdict"]

#: Published mean absolute errors on the ten OrthoLoad subjects H1–H10 (Fischer et al.
#: 2021, J Biomech 110526) [% body weight]: the figures a model here should beat.
PEER_MAE_PBW = {"HipJointForceModel, best static model": 12.6,
                "HipJointForceModel, Iglič model": 16.5}


@dataclass(frozen=True)
class ModelScore:
    """One predictor scored on one folder.

    Attributes
    ----------
    key : str
        ``reduction``, ``so9:F1`` …, ``baseline:constant_loo``, ``baseline:reference``,
        ``baseline:constant_train``.
    label : str
        Human-readable name.
    kind : {"model", "baseline"}
    predicted_bw : dict
        Subject → predicted |R|/W_B [1] (only subjects that entered).
    excluded : dict
        Subject → reason it was left out.
    n : int
        Subjects that entered.
    mae_pbw, rmse_pbw, bias_pbw : float
        Mean absolute, root-mean-square and mean error [% body weight] (NaN for n = 0).
    r, p : float or None
        Pearson's correlation of predicted and measured and its two-sided p-value (None
        where undefined).
    """

    key: str
    label: str
    kind: str
    predicted_bw: dict[str, float]
    excluded: dict[str, str] = field(default_factory=dict)
    n: int = 0
    mae_pbw: float = math.nan
    rmse_pbw: float = math.nan
    bias_pbw: float = math.nan
    r: float | None = None
    p: float | None = None


def _score(key: str, label: str, kind: str, measured: dict[str, float],
           predicted: dict[str, float], excluded: dict[str, str]) -> ModelScore:
    names = [s for s in measured if s in predicted]
    y = np.array([measured[s] for s in names])
    yhat = np.array([predicted[s] for s in names])
    e = 100.0 * (yhat - y)
    r = p = None
    if len(names) >= 3 and np.ptp(y) > 0 and np.ptp(yhat) > 0:
        res = stats.pearsonr(yhat, y)
        r, p = float(res.statistic), float(res.pvalue)
    if not names:
        return ModelScore(key, label, kind, {}, excluded)
    return ModelScore(key, label, kind, {s: predicted[s] for s in names}, excluded,
                      len(names), float(np.mean(np.abs(e))), float(np.sqrt(np.mean(e**2))),
                      float(np.mean(e)), r, p)


def _reduction(g: dict[str, float]) -> float:
    res = resultant_force(g["l"], g["C"], g["H"], g["z"], g["x"], strict=False)
    if not bool(res.valid):
        raise ValueError("outside the reduction model's domain (a negative muscle-group "
                         "tension or a singular system)")
    return float(res.magnitude)


def _predict_each(people: Sequence[Subject], geometry: dict[str, dict[str, float]],
                  predict: Callable[[dict[str, float]], float]
                  ) -> tuple[dict[str, float], dict[str, str]]:
    out, excluded = {}, {}
    for p in people:
        try:
            value = predict(geometry[p.name])
        except (ValueError, OptimisationError) as exc:
            excluded[p.name] = str(exc)
            continue
        if math.isfinite(value):
            out[p.name] = value
        else:
            excluded[p.name] = "no finite prediction"
    return out, excluded


def _optimisation_scores(people: Sequence[Subject], geometry: dict[str, dict[str, float]],
                         measured: dict[str, float], models: Sequence[str]
                         ) -> list[ModelScore]:
    # One equilibrium problem per subject and model, every criterion solved on it.
    pred: dict[tuple[str, str], dict[str, float]] = {}
    excl: dict[tuple[str, str], dict[str, str]] = {}
    for m in models:
        for c in CRITERIA:
            pred[m, c], excl[m, c] = {}, {}
    for p in people:
        g = geometry[p.name]
        try:
            geo = PatientGeometry(g["l"], g["C"], g["H"], g["z"], g["x"])
        except InputRangeError as exc:
            for key in excl:
                excl[key][p.name] = f"geometry outside the muscle model's range: {exc}"
            continue
        for m in models:
            problem = equilibrium_problem(m, geometry=geo, body_weight=p.body_weight_n)
            for c in CRITERIA:
                try:
                    pred[m, c][p.name] = optimise(problem, c).R_bw_magnitude
                except OptimisationError as exc:
                    excl[m, c][p.name] = f"no solution: {exc}"
    return [_score(f"so{m}:{c}", f"{m} muscles, {CRITERIA[c].label}", "model", measured,
                   pred[m, c], excl[m, c]) for m in models for c in CRITERIA]


def score_models(people: Sequence[Subject], activity: str = "OLS",
                 definitions: Definitions = CHOSEN, *,
                 train_mean_bw: float | None = None,
                 models: Sequence[str] = MODELS) -> list[ModelScore]:
    """Score every model and baseline on the subjects measured in ``activity``.

    Parameters
    ----------
    people : sequence of Subject
        Subjects of one folder; those without ``activity`` are ignored (the caller lists
        them as skipped).
    activity : str, optional
        Activity of the measured force (``OLS``).
    definitions : Definitions, optional
        Landmark definitions (docs/validation.md).
    train_mean_bw : float, optional
        Mean measured |R|/W_B of a training cohort: adds the baseline "constant from the
        training subjects".
    models : sequence of str, optional
        Muscle models to score with every criterion (``()`` for none).

    Returns
    -------
    list of ModelScore
        The reduction model, the static-optimisation models (model-major, criterion order
        of the registry), then the baselines.
    """
    measured_people = [p for p in people if activity in p.forces_bw]
    measured = {p.name: float(np.linalg.norm(p.forces_bw[activity]))
                for p in measured_people}
    geometry = {p.name: p.geometry(definitions) for p in measured_people}
    pred, excl = _predict_each(measured_people, geometry, _reduction)
    out = [_score("reduction", "reduction model (Iglič)", "model", measured, pred, excl)]
    out += _optimisation_scores(measured_people, geometry, measured, models)
    total = sum(measured.values())
    loo = {s: (total - y) / (len(measured) - 1) for s, y in measured.items()} \
        if len(measured) > 1 else {}
    out.append(_score("baseline:constant_loo", "constant: mean of the other subjects "
                      "(leave-one-out)", "baseline", measured, loo,
                      {} if loo else {s: "needs two subjects or more" for s in measured}))
    ref = _reduction(dict(REFERENCE_PELVIS_M))
    out.append(_score("baseline:reference", f"unscaled reference pelvis (R/W_B = {ref:.3f} "
                      "for everybody)", "baseline", measured, dict.fromkeys(measured, ref),
                      {}))
    if train_mean_bw is not None:
        out.append(_score("baseline:constant_train", f"constant: mean of the training "
                          f"subjects ({train_mean_bw:.3f} W_B)", "baseline", measured,
                          dict.fromkeys(measured, train_mean_bw), {}))
    return out


def verdict(scores: Sequence[ModelScore]) -> dict[str, Any]:
    """Whether the product's model, and the best of all models, beat the baselines.

    The constant to beat is the better (lower MAE) of the leave-one-out constant and,
    when scored, the constant from the training subjects. The best model is chosen on the
    very subjects it is scored on, so its score is optimistic; the reduction model (the
    product's clinical model) involves no such choice.

    Returns
    -------
    dict
        ``reduction_mae_pbw``, ``best_model`` (key), ``best_mae_pbw``, ``constant``
        (key of the constant baseline), ``constant_mae_pbw``, ``reduction_beats_constant``,
        ``best_beats_constant``, ``best_beats_peer`` (bool), ``text`` (plain sentences).
    """
    by_key = {s.key: s for s in scores}
    models = [s for s in scores if s.kind == "model" and s.n > 0]
    consts = [by_key[k] for k in ("baseline:constant_loo", "baseline:constant_train")
              if k in by_key and by_key[k].n > 0]
    red = by_key.get("reduction")
    if not models or not consts or red is None or red.n == 0:
        return {"reduction_mae_pbw": None, "best_model": None, "best_mae_pbw": None,
                "constant": None, "constant_mae_pbw": None,
                "reduction_beats_constant": False, "best_beats_constant": False,
                "best_beats_peer": False, "text": "Too few subjects to score the models."}
    best = min(models, key=lambda s: s.mae_pbw)
    const = min(consts, key=lambda s: s.mae_pbw)
    peer = min(PEER_MAE_PBW.values())
    red_beats, best_beats = red.mae_pbw < const.mae_pbw, best.mae_pbw < const.mae_pbw
    text = (f"The reduction model scores {red.mae_pbw:.1f} %BW on {red.n} subjects, "
            f"{'better' if red_beats else 'no better'} than a constant prediction "
            f"({const.label}: {const.mae_pbw:.1f} %BW). ")
    if best.key != red.key:
        text += (f"The best of all {len(models)} models on these subjects, {best.label}, "
                 f"scores {best.mae_pbw:.1f} %BW (chosen on the same subjects, so "
                 "optimistic). ")
    text += (f"{'A' if best.mae_pbw < peer else 'No'} model beats the best published "
             f"figure ({peer:.1f} %BW, Fischer et al. 2021, on H1–H10).")
    if not best_beats:
        text += " On these subjects no model shows patient-specific skill."
    return {"reduction_mae_pbw": red.mae_pbw, "best_model": best.key,
            "best_mae_pbw": best.mae_pbw, "constant": const.key,
            "constant_mae_pbw": const.mae_pbw, "reduction_beats_constant": red_beats,
            "best_beats_constant": best_beats, "best_beats_peer": best.mae_pbw < peer,
            "text": text}


def _num(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def scores_json(scores: Sequence[ModelScore]) -> list[dict[str, Any]]:
    """The ``models`` list of ``hipstress validate --json``."""
    return [{"key": s.key, "label": s.label, "kind": s.kind, "n": s.n,
             "mae_pbw": _num(s.mae_pbw), "rmse_pbw": _num(s.rmse_pbw),
             "bias_pbw": _num(s.bias_pbw), "correlation": {"r": _num(s.r), "p": _num(s.p)},
             "predicted_bw": s.predicted_bw,
             "excluded": [{"name": k, "reason": v} for k, v in s.excluded.items()]}
            for s in scores]
