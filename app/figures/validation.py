"""Figures of the in-vivo validation (docs/validation.md, the ``/validation`` page).

Plain SVG written by hand (no matplotlib: the page draws it on every request and the
figures are small): :func:`scatter_svg` plots the predicted against the measured hip
force with the identity line; :func:`landmarks_svg` draws one subject's landmarks in the
radiograph frame with the five parameters of the reduction model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from html import escape

__all__ = ["scatter_svg", "landmarks_svg"]

_FONT = 'font-family="DejaVu Sans, Arial, sans-serif"'


def _ticks(lo: float, hi: float, step: float) -> list[float]:
    first = math.ceil(lo / step) * step
    return [round(first + i * step, 6) for i in range(int((hi - first) / step + 1e-9) + 1)]


def scatter_svg(names: Sequence[str], measured_bw: Sequence[float],
                predicted_bw: Sequence[float],
                reference_bw: Sequence[float] | None = None,
                title: str = "Hip joint force: reduction model against in-vivo") -> str:
    """Predicted against measured |R|/W_B, one point per subject, identity line.

    Parameters
    ----------
    names : sequence of str
        Subject labels.
    measured_bw, predicted_bw : sequence of float
        |R|/W_B measured by the implant and predicted by the model [1] (NaN: no
        prediction, not drawn).
    reference_bw : sequence of float, optional
        Prediction of the unscaled reference pelvis, drawn as open markers [1].
    title : str, optional

    Returns
    -------
    str
        An ``<svg>`` element (no XML prolog); axes in % body weight.
    """
    size, left, bottom, top, right = 420, 64, 56, 36, 16
    values = [v for v in (*measured_bw, *predicted_bw, *(reference_bw or ()))
              if math.isfinite(v)]
    lo = math.floor(min(values, default=1.5) * 10 - 1) * 10.0  # [%BW]
    hi = math.ceil(max(values, default=3.5) * 10 + 1) * 10.0
    w = size - left - right
    h = size - top - bottom

    def px(v: float) -> float:
        return left + (v * 100 - lo) / (hi - lo) * w

    def py(v: float) -> float:
        return top + h - (v * 100 - lo) / (hi - lo) * h

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{size}" height="{size}" '
           f'viewBox="0 0 {size} {size}" role="img" aria-label="{escape(title)}" {_FONT} '
           'font-size="12">',
           f'<title>{escape(title)}</title>',
           f'<text x="{size / 2}" y="20" text-anchor="middle" font-size="13">'
           f'{escape(title)}</text>',
           f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="none" stroke="#444"/>']
    step = 20.0 if hi - lo <= 200 else 50.0
    for t in _ticks(lo, hi, step):
        x, y = px(t / 100), py(t / 100)
        out.append(f'<line x1="{x:.1f}" y1="{top + h}" x2="{x:.1f}" y2="{top + h + 5}" '
                   'stroke="#444"/>')
        out.append(f'<text x="{x:.1f}" y="{top + h + 18}" text-anchor="middle">{t:g}</text>')
        out.append(f'<line x1="{left - 5}" y1="{y:.1f}" x2="{left}" y2="{y:.1f}" '
                   'stroke="#444"/>')
        out.append(f'<text x="{left - 8}" y="{y + 4:.1f}" text-anchor="end">{t:g}</text>')
    out.append(f'<text class="axis-x" x="{left + w / 2}" y="{size - 12}" '
               'text-anchor="middle">measured |R| [% body weight]</text>')
    out.append(f'<text class="axis-y" transform="translate(16 {top + h / 2}) rotate(-90)" '
               'text-anchor="middle">predicted |R| [% body weight]</text>')
    out.append(f'<line class="identity" x1="{px(lo / 100):.1f}" y1="{py(lo / 100):.1f}" '
               f'x2="{px(hi / 100):.1f}" y2="{py(hi / 100):.1f}" stroke="#888" '
               'stroke-dasharray="5 4"><title>identity: predicted = measured</title></line>')
    if reference_bw is not None:
        for n, m, r in zip(names, measured_bw, reference_bw, strict=True):
            if math.isfinite(r):
                out.append(f'<circle class="reference" cx="{px(m):.1f}" cy="{py(r):.1f}" r="5" '
                           f'fill="none" stroke="#999"><title>{escape(n)} reference pelvis: '
                           f'{r * 100:.0f} %BW</title></circle>')
    for n, m, p in zip(names, measured_bw, predicted_bw, strict=True):
        if not math.isfinite(p):
            continue
        out.append(f'<circle class="subject" cx="{px(m):.1f}" cy="{py(p):.1f}" r="5" '
                   f'fill="#1f5fa8"><title>{escape(n)}: measured {m * 100:.0f} %BW, '
                   f'predicted {p * 100:.0f} %BW</title></circle>')
        out.append(f'<text x="{px(m) + 7:.1f}" y="{py(p) - 6:.1f}" font-size="11">'
                   f'{escape(n)}</text>')
    ly = top + 14
    out.append(f'<circle cx="{left + 12}" cy="{ly}" r="5" fill="#1f5fa8"/>'
               f'<text x="{left + 22}" y="{ly + 4}">landmark geometry</text>')
    if reference_bw is not None:
        out.append(f'<circle cx="{left + 12}" cy="{ly + 18}" r="5" fill="none" stroke="#999"/>'
                   f'<text x="{left + 22}" y="{ly + 22}">reference pelvis</text>')
    out.append("</svg>")
    return "\n".join(out)


def landmarks_svg(points_mm: dict[str, tuple[float, float]],
                  params_mm: dict[str, float], title: str) -> str:
    """One hip's landmarks in the radiograph frame and the five model parameters.

    Parameters
    ----------
    points_mm : dict
        Label → (lateral, superior) coordinates relative to the head centre [mm], e.g.
        ``HJC``, ``HJC other``, ``IT``, ``SIC``, ``GT``, ``T`` (effective attachment
        point). Lateral positive away from the body midline.
    params_mm : dict
        ``l, C, H, z, x`` [mm].
    title : str

    Returns
    -------
    str
        An ``<svg>`` element, lateral drawn to the left as on an AP radiograph of a right
        hip viewed from the front.
    """
    width, height, s = 640, 380, 1.5  # px per mm
    ox, oy = 300.0, 260.0  # head centre

    def p(lat: float, sup: float) -> tuple[float, float]:
        return ox - lat * s, oy - sup * s

    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
           f'viewBox="0 0 {width} {height}" role="img" aria-label="{escape(title)}" {_FONT} '
           'font-size="12">', f'<title>{escape(title)}</title>',
           f'<text x="{width / 2}" y="18" text-anchor="middle" font-size="13">'
           f'{escape(title)}</text>']
    hx, hy = p(0, 0)
    olat = points_mm.get("HJC other", (-params_mm["l"], 0.0))
    ax, ay = p(*olat)
    out.append(f'<line x1="{hx - 120:.1f}" y1="{hy:.1f}" x2="{min(ax + 10, width):.1f}" '
               f'y2="{ay:.1f}" stroke="#bbb"/>')
    out.append(f'<text x="{width - 8}" y="{ay - 6:.1f}" fill="#666" text-anchor="end">'
               f'→ other head centre (l = {params_mm["l"]:.0f} mm)</text>')

    def dim(x1: float, y1: float, x2: float, y2: float, label: str, dx: float = 0,
            dy: float = 0) -> None:
        out.append(f'<line x1="{x1:.1f}" y1="{y1:.1f}" x2="{x2:.1f}" y2="{y2:.1f}" '
                   'stroke="#c0392b" stroke-width="1.5"/>')
        out.append(f'<text x="{(x1 + x2) / 2 + dx:.1f}" y="{(y1 + y2) / 2 + dy:.1f}" '
                   f'fill="#c0392b" text-anchor="middle">{escape(label)}</text>')

    it = p(*points_mm["IT"])
    sic = p(*points_mm["SIC"])
    t = p(*points_mm["T"])
    dim(hx, it[1], it[0], it[1], f"C = {params_mm['C']:.0f} mm", dy=16)
    dim(sic[0] + 30, hy, sic[0] + 30, sic[1], f"H = {params_mm['H']:.0f} mm", dx=48)
    dim(hx, t[1] + 22, t[0], t[1] + 22, f"z = {params_mm['z']:.0f} mm", dy=16)
    dim(t[0] - 16, hy, t[0] - 16, t[1], f"x = {params_mm['x']:.0f} mm", dx=-44, dy=4)
    for label, (lat, sup) in points_mm.items():
        if label == "HJC other":
            continue
        x, y = p(lat, sup)
        colour = "#1f5fa8" if label != "T" else "#c0392b"
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="4" fill="{colour}"/>')
        out.append(f'<text x="{x + 7:.1f}" y="{y - 6:.1f}">{escape(label)}</text>')
    out.append(f'<text x="12" y="{height - 28}" fill="#444">Blue: CT landmarks — head '
               'centre HJC, iliac tubercle IT, top of the iliac crest SIC, trochanter tip GT.'
               '</text>')
    out.append(f'<text x="12" y="{height - 12}" fill="#444">Red: T, effective abductor '
               'attachment point: z = k·z_ref, x = k·x_ref, k = z_GT / 55 mm.</text>')
    out.append("</svg>")
    return "\n".join(out)
