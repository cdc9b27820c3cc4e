"""Activities: a measured hip force over a cycle, read from CSV, and its results as JSON.

CSV format (docs/activity.md): a header row, then one row per sample. The first column
is the time [s] or the % of the cycle (header ``t``, ``time``, ``time_s``, ``cycle``,
``percent`` …); ``Fx``, ``Fy``, ``Fz`` are the force on the femoral head in the pelvic
frame of Bergmann 2001 (x medial, y anterior, z superior) in % body weight. Headers are
matched case-insensitively on their start, so the OrthoLoad column layout (``Time``,
``Fx``, ``Fy``, ``Fz``, ``F``, ``Mx`` …, units in brackets or after ``_``) is read as it
is; other columns are ignored. Separators: comma, semicolon, tab or blanks. A value that
is not a number becomes NaN and its sample is marked ``not_a_number``.
"""

from __future__ import annotations

import csv
import io
import math
import re
from typing import Any

import numpy as np

from app.core.resources import asset_dir
from hipmodel.activity import ActivityResult, OrientationSeries, synthetic_walking

__all__ = ["ActivityFormatError", "MAX_SAMPLES", "MAX_UPLOAD_BYTES", "parse_csv", "result_json",
           "synthetic_csv", "EXAMPLE_PATH"]

#: Largest number of samples accepted (an OrthoLoad trial at 100 Hz is a few thousand).
MAX_SAMPLES = 20000
#: Largest activity CSV a page accepts (the activity and cup pages; app.core.limits
#: lets their request bodies through up to this plus the form envelope).
MAX_UPLOAD_BYTES = 2 * 1024 * 1024
#: Longest value of one CSV field [characters] (a number needs a few dozen).
MAX_FIELD_CHARS = 1000
#: The shipped synthetic example (made by :func:`synthetic_csv`).
EXAMPLE_PATH = asset_dir("docs") / "data" / "synthetic_walking.csv"
_TIME = re.compile(r"^(t|time|cycle|percent|%|gait|sample)", re.I)
_UNIT = re.compile(r"[\s\[(_].*$")


class ActivityFormatError(ValueError):
    """The CSV cannot be read as a force series (message says why)."""


def _sniff(text: str) -> str:
    head = text.splitlines()[0] if text else ""
    for d in (";", "\t", ","):
        if d in head:
            return d
    return " "


def parse_csv(text: str) -> tuple[np.ndarray, np.ndarray, str]:
    """Samples of a force series: times, forces (n, 3) [% BW] and the time column's name.

    Raises
    ------
    ActivityFormatError
        Without a header naming a time column and Fx, Fy, Fz, with no sample or more
        than :data:`MAX_SAMPLES`, or rows with fewer columns than the header.
    """
    text = text.lstrip("\ufeff")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ActivityFormatError("the file is empty")
    delim = _sniff(lines[0])
    try:
        rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delim,
                               skipinitialspace=True))
    except csv.Error as exc:  # e.g. a field over the csv module's 131,072 characters
        message = (f"a value is longer than {MAX_FIELD_CHARS:,} characters"
                   if "field limit" in str(exc) else f"the CSV cannot be read: {exc}")
        raise ActivityFormatError(message) from None
    if any(len(c) > MAX_FIELD_CHARS for r in rows for c in r):
        raise ActivityFormatError(f"a value is longer than {MAX_FIELD_CHARS:,} characters")
    rows = [[c.strip() for c in r if c.strip() != "" or delim != " "] for r in rows]
    header = [_UNIT.sub("", h.strip()).lower() for h in rows[0]]
    try:
        cols = [header.index(k) for k in ("fx", "fy", "fz")]
    except ValueError:
        raise ActivityFormatError(
            "the header must name the columns Fx, Fy and Fz (pelvic frame, % body weight); "
            f"found {_shown(rows[0]) or 'nothing'}") from None
    tcol = next((i for i, h in enumerate(rows[0]) if _TIME.match(h.strip())), None)
    if tcol is None:
        raise ActivityFormatError("the first columns must include a time or % cycle column "
                                  "(header t, time, cycle or percent)")
    data = rows[1:]
    if not data:
        raise ActivityFormatError("no samples after the header")
    if len(data) > MAX_SAMPLES:
        raise ActivityFormatError(f"at most {MAX_SAMPLES} samples, got {len(data)}")
    need = max(cols + [tcol]) + 1
    t = np.empty(len(data))
    F = np.empty((len(data), 3))
    for k, r in enumerate(data):
        if len(r) < need:
            raise ActivityFormatError(f"row {k + 2} has {len(r)} columns, {need} needed")
        t[k] = _num(r[tcol])
        F[k] = [_num(r[c]) for c in cols]
    return t, F, rows[0][tcol].strip()


def _shown(names: list[str], most: int = 12) -> str:
    """Header names for a message: a few, each short (never a whole 2 MiB line)."""
    cut = [n if len(n) <= 40 else n[:40] + "…" for n in names[:most]]
    return ", ".join(cut) + (f" and {len(names) - most:,} more" if len(names) > most else "")


def _num(s: str) -> float:
    try:
        v = float(s.replace(",", ".")) if s.count(",") == 1 and "." not in s else float(s)
    except ValueError:
        return math.nan
    return v if math.isfinite(v) else math.nan


def _f(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _orientation(o: OrientationSeries, i: int) -> dict[str, Any]:
    d: dict[str, Any] = {"theta_Ra_deg": _f(math.degrees(o.theta_ra[i])),
                         "pole_theta_deg": _f(math.degrees(o.pole_theta[i])),
                         "pmax_bw": _f(o.p_max[i]), "valid": bool(o.valid[i])}
    if not o.valid[i]:
        d["reason"] = str(o.reason[i])
    return d


def _maximum(res: ActivityResult, values: np.ndarray) -> dict[str, Any] | None:
    if not np.isfinite(values).any():
        return None
    i = int(np.nanargmax(values))
    return {"index": i, "t": float(res.t[i]), "value": float(values[i])}


def result_json(res: ActivityResult, *, beta_normal_deg: float, beta_dysplastic_deg: float,
                gamma_deg: float, r_mm: float, time_column: str = "t") -> dict[str, Any]:
    """The JSON of ``hipstress activity --json``: ``samples``, ``maxima``, ``settings``.

    Each sample: ``t``, ``R_bw``, ``theta_Ra_deg`` (normal orientation), ``valid`` (both
    orientations valid), ``normal`` / ``dysplastic``: ``theta_Ra_deg``,
    ``pole_theta_deg`` (Θ_a, from the acetabular axis), ``pmax_bw`` [m⁻²], ``valid`` and
    ``reason`` when not valid. ``maxima``: the sample of largest R/W_B and of largest
    p_max/W_B per orientation (``index``, ``t``, ``value``).
    """
    samples = []
    for i in range(len(res.t)):
        n, d = _orientation(res.normal, i), _orientation(res.dysplastic, i)
        samples.append({"t": _f(res.t[i]), "R_bw": _f(res.R_bw[i]),
                        "theta_Ra_deg": n["theta_Ra_deg"], "valid": n["valid"] and d["valid"],
                        "normal": n, "dysplastic": d})
    return {
        "settings": {"beta_normal_deg": beta_normal_deg,
                     "beta_dysplastic_deg": beta_dysplastic_deg, "gamma_deg": gamma_deg,
                     "r_mm": r_mm, "time_column": time_column, "force_unit": "% body weight",
                     "frame": "pelvic (Bergmann 2001): x medial, y anterior, z superior"},
        "samples": samples,
        "maxima": {"R_bw": _maximum(res, res.R_bw),
                   "normal_pmax_bw": _maximum(res, res.normal.p_max),
                   "dysplastic_pmax_bw": _maximum(res, res.dysplastic.p_max)},
        "invalid_samples": int(sum(not s["valid"] for s in samples)),
    }


def synthetic_csv() -> str:
    """The synthetic example series as CSV (``cycle_pct, Fx, Fy, Fz`` in % BW)."""
    t, F = synthetic_walking()
    lines = ["# Synthetic walking cycle made by hipmodel.activity.synthetic_walking "
             "(not measured data).",
             "# Force on the femoral head, pelvic frame (x medial, y anterior, z superior), "
             "% body weight.", "cycle_pct,Fx,Fy,Fz"]
    lines += [f"{a:.1f},{b:.2f},{c:.2f},{d:.2f}" for a, (b, c, d) in zip(t, F, strict=True)]
    return "\n".join(lines) + "\n"
