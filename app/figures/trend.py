"""The small trend chart of one hip: peak contact stress and centre-edge angle of its
analyses over time, as inline SVG (real text, no script; it scales to its column and fits a
390 px phone)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from html import escape

from app.figures.common import _FONT

__all__ = ["TrendPoint", "trend_svg"]

_W, _PANEL_H, _GAP = 320.0, 70.0, 26.0
_LEFT, _RIGHT, _TOP = 46.0, 10.0, 18.0
_TEXT = 10.0  # [px of the viewBox]; the chart is drawn at its column's width
_COLOURS = {"pmax": "#b35c00", "ce": "#41586e"}


@dataclass(frozen=True)
class TrendPoint:
    """One analysis on the chart: its id, date and values (None: not evaluated)."""

    analysis_id: int
    created_at: datetime
    pmax: float | None
    ce_deg: float | None


def _fmt(v: float) -> str:
    return (f"{v:.3g}" if abs(v) < 100 else f"{v:.0f}").replace("-", "−")


def _panel(out: list[str], y0: float, title: str, xs: list[float],
           values: list[float | None], colour: str, cls: str) -> None:
    known = [v for v in values if v is not None]
    out.append(f'<text x="2" y="{y0 - 5:.1f}" font-size="{_TEXT}" fill="#333">'
               f'{escape(title)}</text>')
    out.append(f'<rect x="{_LEFT}" y="{y0}" width="{_W - _LEFT - _RIGHT}" '
               f'height="{_PANEL_H}" fill="#fafbfc" stroke="#c9d1d9" stroke-width="0.6"/>')
    if not known:
        out.append(f'<text x="{(_LEFT + _W - _RIGHT) / 2:.1f}" y="{y0 + _PANEL_H / 2 + 3:.1f}"'
                   f' font-size="{_TEXT}" text-anchor="middle" fill="#777">not evaluated'
                   '</text>')
        return
    lo, hi = min(known), max(known)
    pad = (hi - lo) * 0.15 or max(abs(hi) * 0.1, 1.0)
    lo, hi = lo - pad, hi + pad

    def y(v: float) -> float:
        return y0 + _PANEL_H - (v - lo) / (hi - lo) * _PANEL_H

    for v, anchor_y in ((hi - pad, y(hi - pad)), (lo + pad, y(lo + pad))):
        out.append(f'<text x="{_LEFT - 4}" y="{anchor_y + 3.5:.1f}" font-size="{_TEXT}" '
                   f'text-anchor="end" fill="#555">{_fmt(v)}</text>')
    pts = [(x, y(v)) for x, v in zip(xs, values, strict=True) if v is not None]
    if len(pts) > 1:
        path = " ".join(f"{x:.1f},{yy:.1f}" for x, yy in pts)
        out.append(f'<polyline points="{path}" fill="none" stroke="{colour}" '
                   'stroke-width="1.5"/>')
    for (x, yy), v in zip(pts, known, strict=True):
        out.append(f'<circle class="{cls}" cx="{x:.1f}" cy="{yy:.1f}" r="3" '
                   f'fill="{colour}" data-value="{v:.6g}"><title>{_fmt(v)}</title></circle>')


def trend_svg(points: Sequence[TrendPoint], *, side: str, pmax_unit: str) -> str:
    """The trend of one hip: p_max (top) and ϑCE (bottom) of each analysis, oldest left.

    Parameters
    ----------
    points : sequence of TrendPoint
        The analyses of the hip, oldest first; spaced evenly (a label gives the dates).
    side : str
        ``"left"`` or ``"right"`` (for the title).
    pmax_unit : str
        ``"MPa"`` (p_max with body mass) or ``"m⁻²"`` (p_max/W_B), the unit of every
        point's ``pmax``.

    Returns
    -------
    str
        An ``<svg>`` element with a viewBox (width 100 % of its box), a title and a
        description for screen readers.
    """
    n = len(points)
    inner = _W - _LEFT - _RIGHT
    xs = [_LEFT + inner / 2] if n == 1 else [_LEFT + 8 + i * (inner - 16) / (n - 1)
                                             for i in range(n)]
    H = _TOP + 2 * _PANEL_H + _GAP + 22
    label = "p_max" if pmax_unit == "MPa" else "p_max/W_B"
    pid = f"trend-{escape(side)}"
    desc = "; ".join(
        f"#{p.analysis_id} {p.created_at:%Y-%m-%d}: {label} "
        f"{_fmt(p.pmax) if p.pmax is not None else 'not evaluated'} {pmax_unit}, ϑCE "
        f"{_fmt(p.ce_deg) if p.ce_deg is not None else '–'}°" for p in points)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {_W:.0f} {H:.0f}" '
           f'class="trend-chart" data-side="{escape(side)}" data-points="{n}" role="img" '
           f'aria-labelledby="{pid}-title {pid}-desc" font-family="{escape(_FONT)}">',
           f'<title id="{pid}-title">{escape(side)} hip over time: {label} and ϑCE</title>',
           f'<desc id="{pid}-desc">{escape(desc)}</desc>']
    _panel(out, _TOP, f"{label} [{pmax_unit}]", xs, [p.pmax for p in points],
           _COLOURS["pmax"], "pt-pmax")
    _panel(out, _TOP + _PANEL_H + _GAP, "ϑCE [°]", xs, [p.ce_deg for p in points],
           _COLOURS["ce"], "pt-ce")
    if points:
        first, last = points[0].created_at, points[-1].created_at
        dates = f"{first:%Y-%m-%d}" + (f" … {last:%Y-%m-%d}" if n > 1 else "")
        out.append(f'<text x="{_LEFT + inner / 2:.1f}" y="{H - 4:.1f}" font-size="{_TEXT}" '
                   f'text-anchor="middle" fill="#555">{n} analys{"is" if n == 1 else "es"}'
                   f', {dates}</text>')
    out.append("</svg>")
    return "".join(out)
