"""One rounding rule per quantity, for every page, report, PDF and figure.

Files for other programs (JSON, CSV) and the API keep full precision; what a person reads
is rounded here, with the true minus sign (U+2212), so that a value reads the same on
every page and paper.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["DIGITS", "INPUT_LABELS", "fmt", "fmt_quantity", "fmt_criterion", "fmt_against",
           "unit_text"]

#: Decimal places shown for each quantity (keys of the JSON contract).
DIGITS: dict[str, int] = {
    "R_bw": 2,
    "theta_R_deg": 1,
    "pole_theta_deg": 1,
    "theta_a_deg": 1,
    "p0_bw": 0,
    "pmax_bw": 0,
    "p0_mpa": 2,
    "pmax_mpa": 2,
    "gradient_index_bw": 0,
    "gradient_index_mpa_per_m": 1,
    "functional_angle_deg": 1,
    # inputs (clinician's units)
    "l_mm": 1, "c_mm": 1, "h_mm": 1, "z_mm": 1, "x_mm": 1, "r_mm": 1, "ce_deg": 1,
    "weight_kg": 1, "theta_deg": 1, "phi_deg": 1, "size_deg": 1,
}

#: Criterion units of the reading → the same rounding as the quantity they carry.
_UNIT_KEYS = {"deg": "ce_deg", "m^-3": "gradient_index_bw", "MPa": "pmax_mpa",
              "m^-2": "pmax_bw"}
_UNITS = {"m^-2": "m⁻²", "m^-3": "m⁻³", "deg": "°", "1": ""}


def fmt(value: Any, digits: int) -> str:
    """``value`` with ``digits`` decimals and a true minus sign; ``–`` for None/NaN.

    Examples
    --------
    >>> fmt(-3.14159, 2), fmt(None, 1), fmt(True, 0)
    ('−3.14', '–', 'yes')
    """
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    v = float(value)
    if not math.isfinite(v):
        return "–"
    s = f"{v:.{digits}f}"
    if s.startswith("-") and float(s) == 0.0:  # no "−0.0"
        s = s[1:]
    return s.replace("-", "−")


def fmt_quantity(key: str, value: Any) -> str:
    """``value`` of the quantity ``key`` (e.g. ``"R_bw"``) rounded by its rule.

    Examples
    --------
    >>> fmt_quantity("R_bw", 2.7722), fmt_quantity("pmax_bw", 3581.7)
    ('2.77', '3582')
    """
    return fmt(value, DIGITS.get(key, 2))


def unit_text(unit: str) -> str:
    """A unit as typeset for reading: ``m^-2`` → ``m⁻²``, ``deg`` → ``°``."""
    return _UNITS.get(unit, unit)


def fmt_criterion(unit: str, value: Any) -> str:
    """A criterion's value with its unit, rounded as the quantity it carries."""
    key = _UNIT_KEYS.get(unit)
    num = fmt(value, DIGITS[key] if key else 2)
    if value is None:
        return num
    u = unit_text(unit)
    return f"{num}{u}" if u == "°" else f"{num} {u}"


def fmt_against(name: str, symbol: str, unit: str, value: Any, threshold: float) -> str:
    """A criterion's value against its threshold, in words; ``""`` when not evaluated.

    Examples
    --------
    >>> fmt_against("peak_stress", "p_max", "MPa", 5.34, 2.0)
    'p_max 5.34 MPa = 2.7 × the 2 MPa threshold'
    >>> fmt_against("centre_edge_angle", "ϑCE", "deg", -10.0, 20.0)
    'ϑCE −10.0° is 30.0° below the 20° threshold'
    """
    if value is None or not math.isfinite(float(value)):
        return ""
    v = float(value)
    shown = fmt_criterion(unit, v)
    u = unit_text(unit)
    limit = f"{threshold:g}{u}" if u == "°" else f"{threshold:g} {u}"
    if name == "peak_stress" and threshold:
        ratio = v / threshold
        return f"{symbol} {shown} = {fmt(ratio, 1 if ratio >= 1 else 2)} × the {limit} threshold"
    if name == "stress_gradient":
        sign = "positive, above" if v > threshold else "not positive, at or below"
        return f"{symbol} {shown}: {sign} the {limit} threshold"
    side = "below" if v < threshold else "above"
    return f"{symbol} {shown} is {fmt(abs(v - threshold), 1)}{u} {side} the {limit} threshold"


#: The hip inputs as reports and comparisons label them: key, symbol, label, unit.
INPUT_LABELS: list[tuple[str, str, str, str]] = [
    ("c_mm", "C", "pelvic width", "mm"),
    ("h_mm", "H", "pelvic height", "mm"),
    ("z_mm", "z", "greater trochanter, horizontal", "mm"),
    ("x_mm", "x", "greater trochanter, vertical", "mm"),
    ("l_mm", "l", "interhip distance", "mm"),
    ("r_mm", "r", "femoral head radius", "mm"),
    ("ce_deg", "ϑ_CE", "centre-edge angle", "°"),
    ("weight_kg", "m", "body mass", "kg"),
]
