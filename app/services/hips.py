"""Both hips of a patient and their history; two analyses compared.

Each analysis stores the hip it analyses (``Analysis.side``). The patient page shows the
left and the right hip side by side: the current analysis of each (the newest one that no
correction supersedes), its reading and key values, and the analyses of that hip over
time. :func:`comparison` puts two analyses side by side (e.g. before and after an
operation) with the difference of every input and result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.core.formatting import INPUT_LABELS, fmt_quantity
from app.figures.trend import TrendPoint, trend_svg
from app.models import Analysis
from app.services.readings import current_results, summary

__all__ = ["HipPoint", "Hip", "PatientHips", "patient_hips", "point_of", "comparison",
           "trend_chart", "COMPARED"]


@dataclass(frozen=True)
class HipPoint:
    """The key values of one analysis, as the hip columns and the trend chart show them.

    Attributes
    ----------
    analysis : Analysis
    reading : str
        Overall reading of the hip as it is (with a necrosis: the necrotic head).
    R_bw : float
        Hip joint resultant force R/W_B [1].
    pmax_mpa, pmax_bw : float or None
        Peak contact stress [MPa] (with a body mass) and p_max/W_B [m⁻²]; None when the
        stress could not be evaluated.
    ce_deg : float
        Centre-edge angle ϑCE [deg] (an input).
    """

    analysis: Analysis
    reading: str
    R_bw: float | None
    pmax_mpa: float | None
    pmax_bw: float | None
    ce_deg: float | None


def point_of(a: Analysis) -> HipPoint:
    """The key values of ``a`` (its reading re-derived as the pages show it)."""
    s = summary(current_results(a.inputs, a.results))
    ce = a.inputs.get("ce_deg")
    return HipPoint(a, str(s["reading"]), s.get("R_bw"), s.get("pmax_mpa"),
                    s.get("pmax_bw"), float(ce) if ce is not None else None)


@dataclass
class Hip:
    """One hip of a patient: ``side`` (``"left"``, ``"right"`` or None for analyses
    whose side was not recorded), its ``current`` analysis and its analyses
    (``points``, newest first: as listed; ``trend``: current ones, oldest first)."""

    side: str | None
    current: HipPoint | None = None
    points: list[HipPoint] = field(default_factory=list)
    trend: list[HipPoint] = field(default_factory=list)
    chart: str | None = None  # SVG of :func:`trend_chart`


@dataclass
class PatientHips:
    """The left and right hip (always both, possibly without analyses) and the analyses
    without a recorded side (``unrecorded``, None when there are none)."""

    left: Hip
    right: Hip
    unrecorded: Hip | None


def patient_hips(analyses: list[Analysis]) -> PatientHips:
    """Group a patient's analyses (as :func:`app.services.analyses.list_patient_analyses`
    gives them: current first, newest first, then superseded) by the analysed hip."""
    hips: dict[str | None, Hip] = {"left": Hip("left"), "right": Hip("right"),
                                   None: Hip(None)}
    for a in analyses:
        hip = hips[a.side if a.side in ("left", "right") else None]
        p = point_of(a)
        hip.points.append(p)
        if a.is_current:
            if hip.current is None:
                hip.current = p  # current first, newest first
            hip.trend.insert(0, p)
    for hip in hips.values():
        hip.chart = trend_chart(hip)
    other = hips[None]
    return PatientHips(hips["left"], hips["right"], other if other.points else None)


def trend_chart(hip: Hip) -> str | None:
    """The SVG trend of a hip's current analyses (None without any): p_max in MPa when
    every analysis whose stress was evaluated has a body mass, else p_max/W_B [m⁻²] for
    all (one unit per chart), and ϑCE."""
    if hip.side is None or not hip.trend:
        return None
    evaluated = [p for p in hip.trend if p.pmax_bw is not None]
    mpa = bool(evaluated) and all(p.pmax_mpa is not None for p in evaluated)
    pts = [TrendPoint(p.analysis.id, p.analysis.created_at,
                      p.pmax_mpa if mpa else p.pmax_bw, p.ce_deg) for p in hip.trend]
    return trend_svg(pts, side=hip.side, pmax_unit="MPa" if mpa else "m⁻²")


#: Result quantities of a comparison: (summary key, symbol, label, unit).
COMPARED = [
    ("R_bw", "R/W_B", "hip joint resultant force", ""),
    ("theta_R_deg", "ϑ_R", "inclination of R", "°"),
    ("pole_theta_deg", "Θ", "position of the stress pole", "°"),
    ("pmax_bw", "p_max/W_B", "peak contact stress, normalised", "m⁻²"),
    ("pmax_mpa", "p_max", "peak contact stress", "MPa"),
    ("gradient_index_bw", "G_p/W_B", "stress-gradient index", "m⁻³"),
    ("functional_angle_deg", "ϑ_F", "functional angle", "°"),
]
_INPUTS = [
    ("side", "", "analysed hip", ""),
    *INPUT_LABELS,
    ("necrosis.theta_deg", "ϑ_N", "necrosis centre, polar angle", "°"),
    ("necrosis.phi_deg", "φ_N", "necrosis centre, azimuth", "°"),
    ("necrosis.size_deg", "ϑ_0", "necrosis angular radius", "°"),
]


def _get(d: dict[str, Any], dotted: str) -> Any:
    for part in dotted.split("."):
        if not isinstance(d, dict):
            return None
        d = d.get(part)  # type: ignore[assignment]
    return d


def _row(key: str, symbol: str, label: str, unit: str, va: Any, vb: Any) -> dict[str, Any]:
    leaf = key.rsplit(".", 1)[-1]

    def text(v: Any) -> str:
        if v is None:
            return "–"
        return fmt_quantity(leaf, v) if isinstance(v, int | float) else str(v)

    ta, tb = text(va), text(vb)
    diff = ""
    if isinstance(va, int | float) and isinstance(vb, int | float) and ta != tb:
        d = fmt_quantity(leaf, vb - va)
        diff = d if d.startswith("-") else "+" + d
        diff = diff.replace("-", "−")
    elif ta != tb:
        diff = "changed"
    return {"key": key, "symbol": symbol, "label": label, "unit": unit, "a": ta, "b": tb,
            "diff": diff, "changed": ta != tb}


def comparison(a: Analysis, b: Analysis) -> dict[str, Any]:
    """Two analyses side by side: ``inputs`` and ``results`` rows ``{key, symbol, label,
    unit, a, b, diff, changed}`` (``diff`` = b − a, rounded as the quantity, empty when
    the shown values agree) and both ``readings``.

    The results are those of the hip as it is (:func:`app.services.readings.summary`:
    with a necrosis, the necrotic head).
    """
    ia, ib = {**a.inputs, "side": a.side}, {**b.inputs, "side": b.side}
    sa = summary(current_results(a.inputs, a.results))
    sb = summary(current_results(b.inputs, b.results))
    inputs = [_row(k, sym, lab, u, _get(ia, k), _get(ib, k)) for k, sym, lab, u in _INPUTS
              if _get(ia, k) is not None or _get(ib, k) is not None or k == "side"]
    results = [_row(k, sym, lab, u, sa.get(k), sb.get(k)) for k, sym, lab, u in COMPARED
               if sa.get(k) is not None or sb.get(k) is not None]
    results.append(_row("reading", "", "reading", "", sa["reading"].replace("_", " "),
                        sb["reading"].replace("_", " ")))
    results.append(_row("basis", "", "head described", "", sa["basis"], sb["basis"]))
    return {"inputs": inputs, "results": results}
