"""Nomogram readings in the clinician's units (docs/nomograms.md).

:func:`reading_from_values` takes the inputs in mm, degrees and N (as the sliders and the
CLI give them), :func:`reading_from_analysis` those of a stored analysis, and
:func:`reading_json` returns the reading path as the JSON of ``/research/nomograms/
reading.json``: the three values read off, the estimate, the direct computation and the
relative difference.
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Mapping
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

import numpy as np

from hipmodel.indices import GRAVITY
from hipmodel.nomograms import (
    CHART_X,
    RULES,
    Reading,
    read_nomograms,
    reading_errors,
    synthetic_cohort,
)
from hipmodel.validation import check_range

__all__ = ["DEFAULTS", "RULES", "SLIDERS", "both_rules_json", "error_table",
           "error_table_if_ready", "reading_from_values",
           "reading_from_analysis", "reading_json"]

#: Default inputs: the worked example of §7 [mm, deg, N].
DEFAULTS: dict[str, float] = {"l_mm": 170.0, "c_mm": 45.0, "h_mm": 130.0, "z_mm": 40.0,
                              "ce_deg": 25.0, "r_mm": 25.0, "weight_n": 750.0}
#: Slider ranges (name, label, unit, min, max, step): the drawn ranges of the charts.
SLIDERS: list[tuple[str, str, str, float, float, float]] = [
    ("l_mm", "Interhip distance l", "mm", 100.0, 220.0, 1.0),
    ("c_mm", "Pelvic width C", "mm", 30.0, 70.0, 1.0),
    ("h_mm", "Pelvic height H", "mm", 120.0, 150.0, 1.0),
    ("z_mm", "Trochanter z", "mm", 40.0, 80.0, 1.0),
    ("ce_deg", "Centre-edge angle ϑCE", "°", 5.0, 55.0, 1.0),
    ("r_mm", "Head radius r", "mm", 18.0, 35.0, 0.5),
    ("weight_n", "Body weight W_B", "N", 300.0, 1500.0, 10.0),
]


def reading_from_values(values: Mapping[str, float], x_mm: float | None = None,
                        rule: str = "interpolated") -> Reading:
    """Read the nomograms for inputs in mm, degrees and N, by ``rule`` (``"nearest"``:
    the dissertation's nearest chart, panel and curve; ``"interpolated"``: ours).

    Raises
    ------
    hipmodel.validation.InputRangeError
        For a value outside its physiological range.
    ValueError
        For a non-finite value or a body weight not in (0, 5000] N.
    """
    v = {k: float(values.get(k, DEFAULTS[k])) for k in DEFAULTS}
    if not all(math.isfinite(x) for x in v.values()):
        raise ValueError("every input must be a finite number")
    if not 0 < v["weight_n"] <= 5000:
        raise ValueError("body weight W_B must lie in (0, 5000] N")
    m = {k: v[k] / 1000 for k in ("l_mm", "c_mm", "h_mm", "z_mm", "r_mm")}
    for k, val in m.items():
        check_range(k, val)
    ce = math.radians(v["ce_deg"])
    check_range("ce_deg", ce)
    x = CHART_X if x_mm is None else x_mm / 1000
    return read_nomograms(m["l_mm"], m["c_mm"], m["h_mm"], m["z_mm"], ce, m["r_mm"],
                          v["weight_n"], x, rule)


def reading_from_analysis(inputs: Mapping[str, Any], rule: str = "interpolated") -> Reading:
    """Read the nomograms for a stored analysis (its own x in the direct computation;
    without a body mass, W_B of the worked example)."""
    vals = {k: float(inputs[k]) for k in ("l_mm", "c_mm", "h_mm", "z_mm", "ce_deg", "r_mm")}
    kg = inputs.get("weight_kg")
    vals["weight_n"] = float(kg) * GRAVITY if kg else DEFAULTS["weight_n"]
    return reading_from_values(vals, float(inputs["x_mm"]), rule)


@functools.cache
def error_table() -> tuple[dict[str, Any], ...]:
    """The reading error of p_max by each rule over :func:`hipmodel.nomograms.
    synthetic_cohort` (200 hips), against the direct computation with the hip's own x
    and with the chart's x: ``rule``, ``direct_x`` (``"own"``/``"chart"``), ``n``,
    ``mean_pct``, ``p95_pct``, ``max_pct`` [%]. Fixed cohort: computed once."""
    cohort = synthetic_cohort()
    rows = []
    for rule in RULES:
        for direct_x in ("own", "chart"):
            e = 100 * reading_errors(cohort, use_chart_x=direct_x == "chart", rule=rule)
            rows.append({"rule": rule, "direct_x": direct_x, "n": int(e.size),
                         "mean_pct": float(e.mean()), "p95_pct": float(np.percentile(e, 95)),
                         "max_pct": float(e.max())})
    return tuple(rows)


def reading_json(rd: Reading) -> dict[str, Any]:
    """The reading path: inputs, steps J.1 → J.2–J.6 → J.7–J.9, estimate and direct."""
    i = rd.inputs
    mpa = 1e-6
    return {
        "inputs": {"l_mm": i["l"] * 1000, "c_mm": i["C"] * 1000, "h_mm": i["H"] * 1000,
                   "z_mm": i["z"] * 1000, "x_mm": i["x"] * 1000,
                   "ce_deg": math.degrees(i["theta_ce"]), "r_mm": i["r"] * 1000,
                   "weight_n": i["W_B"]},
        "chart_x_mm": CHART_X * 1000,
        "steps": [
            {"chart": "J1", "abscissa": {"half_l_cm": i["l"] * 50}, "curve": {"z_cm": i["z"] * 100},
             "value": {"R_bw": rd.R_bw}},
            {"chart": f"J{rd.chart_c + 2}", "abscissa": {"half_l_cm": i["l"] * 50},
             "curve": {"c_cm": i["C"] * 100, "h_cm": i["H"] * 100, "z_cm": i["z"] * 100},
             "value": {"theta_R_deg": math.degrees(rd.theta_R)}},
            {"chart": _j7_chart(math.degrees(rd.theta_R + i["theta_ce"])),
             "abscissa": {"theta_R_plus_ce_deg": math.degrees(rd.theta_R + i["theta_ce"])},
             "curve": {"R_bw": rd.R_bw}, "value": {"pmax_r2_bw": rd.pr2_bw}},
        ],
        "nomogram": {"R_bw": rd.R_bw, "theta_R_deg": math.degrees(rd.theta_R),
                     "pmax_mpa": rd.p_max * mpa},
        "direct": {"R_bw": rd.direct["R_bw"], "theta_R_deg": math.degrees(rd.direct["theta_R"]),
                   "pmax_mpa": rd.direct["p_max"] * mpa},
        "relative_difference": rd.relative_difference,
        "off_chart": rd.off_chart,
        "rule": rd.rule,
    }


_error_job: Future[tuple[dict[str, Any], ...]] | None = None
_error_lock = threading.Lock()


def error_table_if_ready(wait_s: float) -> tuple[dict[str, Any], ...] | None:
    """:func:`error_table` for a page: computed once in a worker thread (800 readings),
    waiting at most ``wait_s`` [s]; ``None`` while it is still being computed."""
    global _error_job
    with _error_lock:
        if _error_job is None:
            _error_job = ThreadPoolExecutor(1, "nomogram-errors").submit(error_table)
        job = _error_job
    try:
        return job.result(timeout=wait_s)
    except FutureTimeout:
        return None


def both_rules_json(interpolated: Reading, nearest: Reading) -> dict[str, Any]:
    """:func:`reading_json` of the interpolated reading with the estimate by the
    dissertation's nearest rule beside it (``nearest``: ``R_bw``, ``theta_R_deg``,
    ``pmax_mpa``, ``relative_difference``)."""
    out = reading_json(interpolated)
    near = reading_json(nearest)
    out["nearest"] = {**near["nomogram"], "relative_difference": near["relative_difference"]}
    return out


def _j7_chart(angle_deg: float) -> str:
    if angle_deg < 20:
        return "J7"
    return "J8" if angle_deg < 30 else "J9"
