"""The frontal-plane section through the centre of the femoral head, hand-built SVG."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from html import escape
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.figures.common import (
    _FONT,
    _PROFILE_COLOUR,
    CAP_COLOUR,
    FloatArray,
    _Case,
    _case,
    _field,
    _fmt_deg,
)


class _Svg:
    """Tiny SVG builder: every text and attribute value is escaped."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def el(self, tag: str, content: str | None = None, **attrs: Any) -> None:
        a = "".join(
            f' {k.rstrip("_").replace("_", "-")}="{escape(_num(v))}"'
            for k, v in attrs.items()
            if v is not None
        )
        if content is None:
            self.parts.append(f"<{tag}{a}/>")
        else:
            self.parts.append(f"<{tag}{a}>{content}</{tag}>")

    def raw(self, s: str) -> None:
        self.parts.append(s)


def _num(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.2f}".rstrip("0").rstrip(".")
    return str(v)


def _pts(xy: FloatArray) -> str:
    return " ".join(f"{x:.1f},{y:.1f}" for x, y in xy)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Index ranges [i, j) of consecutive True values."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def _text(svg: _Svg, x: float, y: float, s: str, *, size: float = 12, anchor: str = "middle",
          cls: str | None = None, weight: str | None = None, fill: str = "#222") -> None:
    svg.el("text", escape(s), x=x, y=y, font_size=size, text_anchor=anchor, class_=cls,
           font_weight=weight, fill=fill, font_family=_FONT)


def _arc_path(cx: float, cy: float, rad: float, a0: float, a1: float) -> str:
    """SVG path of a circular arc between frontal angles a0 → a1 [rad] (from the
    vertical upwards, positive lateral = screen left)."""
    t = np.linspace(a0, a1, max(2, int(abs(a1 - a0) / 0.02) + 2))
    x = cx - rad * np.sin(t)
    y = cy - rad * np.cos(t)
    return "M " + " L ".join(f"{a:.2f} {b:.2f}" for a, b in zip(x, y, strict=True))


def frontal_section_svg(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    with_necrosis: bool = False,
    stress_scale_bw: float | None = None,
    id_prefix: str | None = None,
) -> str:
    """Frontal-plane section through the centre of the femoral head, as inline SVG.

    Shows the articular circle (radius r), the acetabular shell from the lateral rim
    (ϑCE from the vertical) over the roof to the medial rim 180° away, the vertical and
    ϑCE, the resultant force R on the head (through the centre, ϑR from the vertical),
    the stress pole with Θ, and the contact stress along the loaded arc drawn as a
    radial profile (inwards from the surface, depth ∝ p), with its peak labelled.
    Lateral is on the left.

    Parameters
    ----------
    inputs : mapping
        Stored inputs (``r_mm`` [mm], ``ce_deg`` [deg], ``necrosis`` {``theta_deg``,
        ``phi_deg``, ``size_deg``} [deg] or None, ...).
    results : mapping
        Stored results of the JSON contract (``force``, ``stress``,
        ``necrosis_stress``, ``body_weight_n``).
    with_necrosis : bool, optional
        Draw the stress of the hip with its necrotic cap (``results.necrosis_stress``)
        and the cap itself; if that result is not valid the intact hip is drawn with a
        note saying so.
    stress_scale_bw : float, optional
        p/W_B [m⁻²] drawn at full profile depth. Default: the larger of the intact and
        the necrotic peak, so that both drawings of one record share one scale.
    id_prefix : str, optional
        Prefix of the ``id`` attributes inside the SVG (default: derived from the
        content), so that several drawings can be embedded in one HTML page.

    Returns
    -------
    str
        ``<svg ...>`` element (no XML declaration) with ``viewBox``, ``width``,
        ``height``, ``role="img"``, a ``<title>`` and a ``<desc>``. Elements carry
        classes ``articular-circle``, ``acetabulum``, ``force-arrow``, ``stress-pole``,
        ``stress-profile``, ``peak-label``, ``necrotic-cap``.
    """
    case = _case(inputs, results, with_necrosis, stress_scale_bw)
    if id_prefix is None:
        digest = hashlib.sha1(
            json.dumps([dict(inputs), case.pmax_bw, case.theta_deg, case.necrotic],
                       sort_keys=True, default=str).encode()
        ).hexdigest()[:8]
        id_prefix = f"hs{digest}"
    W, H = 600, 420
    cx, cy, Rp = 215.0, 225.0, 118.0  # head centre and radius [px]
    shell_in, shell_out = Rp + 3.0, Rp + 16.0
    mpa = case.mpa_per_bw
    state = "with necrosis" if case.necrotic else "intact"
    peak = f"{case.pmax_bw:.0f} m⁻²" + (f" ({case.pmax_bw * mpa:.2f} MPa)" if mpa else "")
    title = (
        f"Frontal section of the hip ({state}): peak contact stress p_max/W_B = {peak}, "
        f"stress pole Θ = {_fmt_deg(case.theta_deg)}, R/W_B = {case.R_bw:.2f} at "
        f"ϑR = {_fmt_deg(math.degrees(case.theta_R))}, ϑCE = {_fmt_deg(math.degrees(case.ce))}"
    )
    desc = (
        "Section through the centre of the femoral head in the frontal plane, seen from "
        "the front (lateral on the left). The acetabular shell runs from the lateral rim "
        "over the roof to the medial rim; the orange band inside the head is the contact "
        "stress along the loaded arc."
    )
    if case.note:
        desc = f"{desc} Note: {case.note}" + (f" ({case.note_detail})." if case.note_detail
                                              else ".")
    svg = _Svg()
    svg.raw(
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" '
        f'height="{H}" role="img" aria-labelledby="{id_prefix}-title {id_prefix}-desc" '
        f'class="hip-frontal-section" font-family="{escape(_FONT)}">'
    )
    svg.el("title", escape(title), id=f"{id_prefix}-title")
    svg.el("desc", escape(desc), id=f"{id_prefix}-desc")
    svg.raw(
        f'<defs><pattern id="{id_prefix}-hatch" patternUnits="userSpaceOnUse" width="6" '
        f'height="6" patternTransform="rotate(45)"><rect width="6" height="6" '
        f'fill="{CAP_COLOUR}" fill-opacity="0.35"/><line x1="0" y1="0" x2="0" y2="6" '
        f'stroke="{CAP_COLOUR}" stroke-width="2.2"/></pattern></defs>'
    )
    svg.el("rect", x=0, y=0, width=W, height=H, fill="#ffffff")

    def screen(alpha: FloatArray | float, rad: float) -> FloatArray:
        a = np.asarray(alpha, dtype=float)
        return np.stack([cx - rad * np.sin(a), cy - rad * np.cos(a)], -1)

    # the frontal circle, lateral rim → roof → medial rim (α from the vertical, +lateral)
    alpha = np.linspace(case.ce, case.ce - math.pi, 361)
    plane = np.stack([-np.cos(alpha), np.zeros_like(alpha), -np.sin(alpha)], -1)
    p = _field(case, plane)

    # femoral head and acetabular shell
    svg.el("circle", cx=cx, cy=cy, r=Rp, fill="#f4efe6", stroke="#555", stroke_width=1.5,
           class_="articular-circle")
    shell = np.concatenate([screen(alpha, shell_out), screen(alpha[::-1], shell_in)])
    svg.el("polygon", points=_pts(shell), fill="#9fb4c7", stroke="#41586e", stroke_width=1.2,
           class_="acetabulum")

    # necrotic cap: its section (thick arc on the surface) and its projection (hatched)
    if case.cap_centre is not None:
        _draw_cap(svg, case, cx, cy, Rp, id_prefix)

    # stress profile: depth ∝ p inwards from the surface
    depth = 0.52 * Rp / max(case.scale_bw, 1e-12)
    for i, j in _runs(p > 0):
        i0, j0 = max(i - 1, 0), min(j + 1, len(alpha))
        seg = alpha[i0:j0]
        rad = Rp - depth * p[i0:j0]
        inner = np.stack([cx - rad * np.sin(seg), cy - rad * np.cos(seg)], -1)
        outline = np.concatenate([screen(seg, Rp), inner[::-1]])
        svg.el("polygon", points=_pts(outline), fill=_PROFILE_COLOUR, fill_opacity=0.55,
               stroke="#b35c00", stroke_width=1.2, class_="stress-profile")

    # vertical through the centre, rim line and ϑCE
    svg.el("line", x1=cx, y1=cy - shell_out - 48, x2=cx, y2=cy + Rp + 28, stroke="#333",
           stroke_width=1, stroke_dasharray="5 4", class_="vertical")
    rim_end = screen(case.ce, shell_out + 34)
    svg.el("line", x1=cx, y1=cy, x2=rim_end[0], y2=rim_end[1], stroke="#41586e",
           stroke_width=1, stroke_dasharray="2 3")
    svg.el("path", d=_arc_path(cx, cy, shell_out + 26, 0.0, case.ce), fill="none",
           stroke="#41586e", stroke_width=1.2, class_="ce-angle")
    lab = screen(case.ce / 2, shell_out + 32)
    _text(svg, lab[0] + (-6 if case.ce >= 0 else 6), lab[1],
          f"ϑCE = {_fmt_deg(math.degrees(case.ce))}", size=12,
          anchor="end" if case.ce >= 0 else "start", cls="ce-label", fill="#2b3f52")

    # resultant force R on the head: from the centre, down and (normally) lateral
    tr = case.theta_R
    d = np.array([-math.sin(tr), math.cos(tr)])
    length = 0.74 * Rp
    tip = np.array([cx, cy]) + length * d
    base = tip - 14.0 * d
    nrm = np.array([-d[1], d[0]])
    head = np.stack([tip, base + 6.0 * nrm, base - 6.0 * nrm])
    svg.raw('<g class="force-arrow">')
    svg.el("path", d=f"M {cx:.2f} {cy:.2f} L {base[0]:.2f} {base[1]:.2f}", stroke="#b2182b",
           stroke_width=3.5, fill="none")
    svg.el("polygon", points=_pts(head), fill="#b2182b")
    svg.raw("</g>")
    # ϑR between the downward vertical (α = π) and R (α = π − ϑR), label beside R
    svg.el("path", d=_arc_path(cx, cy, 0.42 * Rp, math.pi, math.pi - tr), fill="none",
           stroke="#b2182b", stroke_width=1, class_="force-angle")
    side = 1.0 if tr >= 0 else -1.0  # +1: R leans laterally (to the left)
    _text(svg, tip[0] - side * 10, tip[1] + 8, f"R/W_B = {case.R_bw:.2f}",
          anchor="end" if tr >= 0 else "start", size=12, cls="force-label", fill="#8c1020",
          weight="bold")
    rl = screen(math.pi - tr, 0.42 * Rp)
    _text(svg, rl[0] - side * 10, rl[1] + 4, f"ϑR = {_fmt_deg(math.degrees(tr))}",
          anchor="end" if tr >= 0 else "start", size=11, cls="force-angle-label",
          fill="#8c1020")

    # stress pole (its direction projected onto the frontal plane)
    a_pole = math.atan2(-case.pole[2], -case.pole[0])
    pp = screen(a_pole, Rp)
    svg.el("line", x1=cx, y1=cy, x2=pp[0], y2=pp[1], stroke="#333", stroke_width=1,
           stroke_dasharray="1 3")
    svg.raw('<g class="stress-pole">')
    svg.el("circle", cx=pp[0], cy=pp[1], r=5.5, fill="#ffffff", stroke="#111", stroke_width=2)
    svg.el("circle", cx=pp[0], cy=pp[1], r=1.8, fill="#111")
    svg.raw("</g>")
    svg.el("path", d=_arc_path(cx, cy, 0.30 * Rp, 0.0, a_pole), fill="none", stroke="#111",
           stroke_width=1)
    pl = screen(a_pole / 2, 0.30 * Rp + 14)
    pole_text = f"Θ = {_fmt_deg(case.theta_deg)}"
    _text(svg, pl[0] + (-4 if a_pole >= 0 else 4), pl[1] + 4, pole_text,
          anchor="end" if a_pole >= 0 else "start", size=11, cls="pole-label")

    # peak of the profile: mark it; label top right with a leader line
    peak_lines = [f"p_max/W_B = {case.pmax_bw:.0f} m⁻²"]
    if mpa:
        peak_lines.append(f"= {case.pmax_bw * mpa:.2f} MPa")
    tx, ty = 2 * cx - 6, 34.0
    if np.any(p > 0):
        k = int(np.argmax(p))
        a_peak = float(alpha[k])
        mark = screen(a_peak, Rp - depth * float(p[k]))
        out = screen(a_peak, shell_out + 8)
        svg.el("circle", cx=mark[0], cy=mark[1], r=2.5, fill="#b35c00")
        width = 7.6 * max(len(line) for line in peak_lines)  # of the bold label [px]
        lead = np.array([mark, out, [tx - width, ty + 15.0 * len(peak_lines) - 9.0]])
        svg.el("polyline", points=_pts(lead), fill="none", stroke="#b35c00",
               stroke_width=0.8, class_="peak-leader")
    spans = "".join(
        f'<tspan x="{tx:.2f}" dy="{0 if n == 0 else 15}">{escape(s)}</tspan>'
        for n, s in enumerate(peak_lines)
    )
    svg.raw(
        f'<text class="peak-label" x="{tx:.2f}" y="{ty:.2f}" font-size="13" '
        f'text-anchor="end" font-weight="bold" fill="#7a3d00" '
        f'font-family="{escape(_FONT)}">{spans}</text>'
    )

    # orientation
    _text(svg, cx, 16, "superior", size=12, fill="#555", cls="orientation")
    _text(svg, 8, cy + 4, "lateral", size=12, anchor="start", fill="#555", cls="orientation")
    _text(svg, 2 * cx - 8, cy + 4, "medial", size=12, anchor="end", fill="#555",
          cls="orientation")

    # summary panel on the right
    x0 = 2 * cx + 10
    lines: list[tuple[str, str | None]] = [
        ("Intact hip" if not case.necrotic else "With necrosis", "bold"),
        (f"R/W_B = {case.R_bw:.3f}", None),
        (f"ϑR = {_fmt_deg(math.degrees(case.theta_R))}", None),
        (f"Θ = {_fmt_deg(case.theta_deg)}", None),
        (f"p_max/W_B = {case.pmax_bw:.0f} m⁻²", None),
    ]
    if mpa:
        lines.append((f"p_max = {case.pmax_bw * mpa:.2f} MPa", None))
    lines.append((f"r = {case.r_mm:.1f} mm", None))
    lines.append((f"ϑCE = {_fmt_deg(math.degrees(case.ce))}", None))
    if case.necrotic and inputs.get("necrosis"):
        n = inputs["necrosis"]
        lines.append(
            (f"cap ϑN {float(n['theta_deg']):.0f}°, φN {float(n['phi_deg']):.0f}°,", None)
        )
        lines.append((f"ϑ0 {float(n['size_deg']):.0f}°", None))
    if not case.in_wba:
        lines.append(("pole beyond the rim", "bold"))
    if case.pole_in_cap:
        lines.append(("pole inside the cap", None))
    for n_line, (s, wgt) in enumerate(lines):
        _text(svg, x0, 40 + 17 * n_line, s, size=12, anchor="start", weight=wgt,
              cls="summary")
    if case.note:
        _wrap_note(svg, case.note, x0, 270.0)
    # legend
    legend = [(f'fill="{_PROFILE_COLOUR}" fill-opacity="0.55" stroke="#b35c00"',
               "contact stress p")]
    if case.cap_centre is not None:
        legend.append((f'fill="url(#{id_prefix}-hatch)" stroke="{CAP_COLOUR}"',
                       "necrotic cap (p = 0)"))
    for n_item, (paint, label) in enumerate(legend):
        y = H - 22 - 20 * (len(legend) - 1 - n_item)
        svg.raw(f'<rect x="{x0:.0f}" y="{y - 10:.0f}" width="18" height="12" {paint}/>')
        _text(svg, x0 + 24, y, label, size=11, anchor="start", cls="legend")
    svg.raw("</svg>")
    return "".join(svg.parts)


def _wrap_note(svg: _Svg, note: str, x: float, y: float, width: int = 20) -> None:
    words, lines, cur = note.split(), [], ""
    for w in words:
        if cur and len(cur) + 1 + len(w) > width:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    lines.append(cur)
    lines = lines[:5]
    y0 = y
    spans = "".join(
        f'<tspan x="{x:.2f}" dy="{0 if i == 0 else 14}">{escape(s)}</tspan>'
        for i, s in enumerate(lines)
    )
    svg.raw(
        f'<text class="note" x="{x:.2f}" y="{y0:.2f}" font-size="11" fill="#9a1b1b" '
        f'font-family="{escape(_FONT)}">{spans}</text>'
    )


def _convex_hull(pts: FloatArray) -> FloatArray:
    """Andrew's monotone chain on 2D points (n, 2) → hull vertices, counter-clockwise."""
    p = sorted({(round(float(a), 3), round(float(b), 3)) for a, b in pts})
    if len(p) < 3:
        return np.asarray(p, dtype=float)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list[tuple[float, float]] = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.asarray(lower[:-1] + upper[:-1], dtype=float)


def _draw_cap(svg: _Svg, case: _Case, cx: float, cy: float, Rp: float, prefix: str) -> None:
    """Necrotic cap: projection onto the frontal plane (hatched) and its section."""
    c = np.asarray(case.cap_centre, dtype=float)
    t0 = case.cap_radius
    # boundary circle of the cap on the unit sphere
    helper = np.array([0.0, 1.0, 0.0]) if abs(c[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(c, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    s = np.linspace(0.0, 2 * math.pi, 181)
    rim = math.cos(t0) * c + math.sin(t0) * (np.outer(np.cos(s), e1) + np.outer(np.sin(s), e2))
    # section: points of the frontal great circle inside the cap
    t = np.linspace(-math.pi, math.pi, 1441)
    circle = np.stack([np.cos(t), np.zeros_like(t), np.sin(t)], -1)
    inside = circle @ c > math.cos(t0)
    proj = np.concatenate([rim, circle[inside]])
    xy = np.stack([cx + Rp * proj[:, 2], cy + Rp * proj[:, 0]], -1)
    hull = _convex_hull(xy)
    svg.raw('<g class="necrotic-cap">')
    svg.el("polygon", points=_pts(hull), fill=f"url(#{prefix}-hatch)", stroke=CAP_COLOUR,
           stroke_width=1, stroke_dasharray="3 2")
    for i, j in _runs(inside):
        arc = circle[i:j]
        pts = np.stack([cx + Rp * arc[:, 2], cy + Rp * arc[:, 0]], -1)
        svg.el("polyline", points=_pts(pts), fill="none", stroke="#c0262f", stroke_width=4.5,
               stroke_linecap="round")
    svg.raw("</g>")


