"""The frontal-plane section through the centre of the femoral head, hand-built SVG.

The drawing is sized for print: one SVG unit is one point when the report lays the
figure out at :data:`WIDTH_MM` wide, and no text is smaller than
:data:`app.figures.common.MIN_TEXT_PT` there (subscripts included).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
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

#: Width at which the report prints the drawing [mm]; the SVG's units are points there.
WIDTH_MM = 58.0
_W = WIDTH_MM / 25.4 * 72  # [pt]
#: Text sizes [pt at WIDTH_MM]: labels, labels with subscripts (their subscripts at
#: _SUB of that), small print (legend, notes).
_LABEL = 8.0
_SYMBOL = 8.6
_SUB = 0.85
_SMALL = 7.5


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
    return " ".join(f"{x:.2f},{y:.2f}" for x, y in xy)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Index ranges [i, j) of consecutive True values."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


_SUBSCRIPT = re.compile(r"_\{([^}]*)\}")


def rich_text(s: str, size: float) -> str:
    """Escaped SVG text content with ``_{...}`` typeset as subscripts.

    A subscript is a ``<tspan>`` at ``_SUB`` × ``size`` shifted down with ``dy`` (which
    browsers and WeasyPrint both honour, unlike ``baseline-shift``), and the text after
    it shifts back up. ``"R/W_{B} = 2.77"`` → R/W<sub>B</sub> = 2.77.
    """
    out: list[str] = []
    pos = 0
    shift = round(0.3 * size, 2)
    for m in _SUBSCRIPT.finditer(s):
        out.append(escape(s[pos:m.start()]))
        out.append(f'<tspan dy="{shift}" font-size="{round(_SUB * size, 2)}">'
                   f"{escape(m.group(1))}</tspan>")
        pos = m.end()
        rest = s[pos:]
        nxt = _SUBSCRIPT.search(s, pos)
        tail = rest if nxt is None else s[pos:nxt.start()]
        # the text after a subscript goes back to the baseline (an empty span would not)
        out.append(f'<tspan dy="{-shift}">{escape(tail) or "&#8203;"}</tspan>')
        pos += len(tail)
    out.append(escape(s[pos:]))
    return "".join(out)


def _text(svg: _Svg, x: float, y: float, s: str, *, size: float = _LABEL,
          anchor: str = "middle", cls: str | None = None, weight: str | None = None,
          fill: str = "#222") -> None:
    svg.el("text", rich_text(s, size), x=x, y=y, font_size=size, text_anchor=anchor,
           class_=cls, font_weight=weight, fill=fill, font_family=_FONT)


def plain_text(s: str) -> str:
    """``_{...}`` markup as plain text (``R/W_{B}`` → ``R/WB``), as SVG readers show it."""
    return _SUBSCRIPT.sub(r"\1", s)


class _Frame:
    """Screen geometry of the drawing: right hips as on the radiograph (lateral left),
    left hips mirrored (lateral right). Angles α are frontal angles from the upward
    vertical, positive lateral, as in the model."""

    def __init__(self, cx: float, cy: float, mirrored: bool) -> None:
        self.cx, self.cy = cx, cy
        self.s = -1.0 if mirrored else 1.0  # screen-x sign of "lateral is left"

    def at(self, alpha: Any, rad: float | FloatArray) -> FloatArray:
        a = np.asarray(alpha, dtype=float)
        return np.stack([self.cx - self.s * rad * np.sin(a), self.cy - rad * np.cos(a)], -1)

    def model(self, pts: FloatArray, rad: float) -> FloatArray:
        """Model-frame points (x down, z medial) projected onto the frontal plane."""
        return np.stack([self.cx + self.s * rad * pts[:, 2], self.cy + rad * pts[:, 0]], -1)

    def arc(self, rad: float, a0: float, a1: float) -> str:
        """SVG path of a circular arc between frontal angles a0 → a1 [rad]."""
        t = np.linspace(a0, a1, max(2, int(abs(a1 - a0) / 0.02) + 2))
        xy = self.at(t, rad)
        return "M " + " L ".join(f"{a:.2f} {b:.2f}" for a, b in xy)

    def band(self, r_in: float, r_out: float, a0: float, a1: float) -> str:
        """SVG path of the ring between radii ``r_in`` < ``r_out`` from frontal angle
        ``a0`` to ``a1`` [rad] (|a1 − a0| ≤ π), drawn with exact circular arcs: four
        path commands instead of a polygon of some 1,400 points, which the PDF renderer
        reads one coordinate at a time."""
        mid = 0.5 * (a0 + a1)  # two arcs of less than 180° each: no ambiguous half circle
        # screen y points down: α decreasing runs clockwise on a right hip (sweep flag 1)
        cw = 1 if (self.s > 0) == (a1 < a0) else 0

        def p(a: float, r: float) -> str:
            x, y = self.at(a, r)
            return f"{x:.2f} {y:.2f}"

        def arc(r: float, sweep: int, a: float) -> str:
            return f"A {r:.2f} {r:.2f} 0 0 {sweep} {p(a, r)}"

        return (f"M {p(a0, r_out)} {arc(r_out, cw, mid)} {arc(r_out, cw, a1)} "
                f"L {p(a1, r_in)} {arc(r_in, 1 - cw, mid)} {arc(r_in, 1 - cw, a0)} Z")

    def lateral_anchor(self, lateral: bool = True) -> str:
        """Text anchor of a label placed beside a point on its lateral (or medial) side."""
        left = (self.s > 0) == lateral
        return "end" if left else "start"

    def dx(self, lateral_px: float) -> float:
        """Screen offset of ``lateral_px`` towards lateral."""
        return -self.s * lateral_px


def frontal_section_svg(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    with_necrosis: bool = False,
    stress_scale_bw: float | None = None,
    id_prefix: str | None = None,
    side: str | None = None,
) -> str:
    """Frontal-plane section through the centre of the femoral head, as inline SVG.

    Shows the articular circle (radius r), the acetabular shell from the lateral rim
    (ϑCE from the vertical) over the roof to the medial rim 180° away, the vertical and
    ϑCE, the resultant force R on the head (through the centre, ϑR from the vertical),
    the stress pole with Θ, and the contact stress along the loaded arc drawn as a
    radial profile (inwards from the surface, depth ∝ p). The peak p_max is marked where
    it is (:func:`hipmodel.peak.peak_location`): at the pole, on the rim, or on the
    border of the necrotic cap. Seen from the front: a right hip has lateral on the
    left, a left hip is mirrored (lateral on the right), as on the radiograph.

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
    side : {"left", "right"} or None, optional
        The patient's side. The model computes in the right-hip convention; a left hip
        is drawn mirrored. None (not recorded): drawn as a right hip, and the figure
        says so.

    Returns
    -------
    str
        ``<svg ...>`` element (no XML declaration) with ``viewBox``, ``width``,
        ``height``, ``role="img"``, a ``<title>`` and a ``<desc>``. Elements carry
        classes ``articular-circle``, ``acetabulum``, ``force-arrow``, ``stress-pole``,
        ``stress-profile``, ``peak-marker``, ``peak-label``, ``necrotic-cap``,
        ``orientation``, ``side-note``.
    """
    case = _case(inputs, results, with_necrosis, stress_scale_bw, side)
    if id_prefix is None:
        digest = hashlib.sha1(
            json.dumps([dict(inputs), case.pmax_bw, case.theta_deg, case.necrotic, side],
                       sort_keys=True, default=str).encode()
        ).hexdigest()[:8]
        id_prefix = f"hs{digest}"
    W = _W
    cx, cy, Rp = W / 2, 96.0, 43.0  # head centre and radius [pt]
    shell_in, shell_out = Rp + 1.5, Rp + 8.0
    fr = _Frame(cx, cy, case.mirrored)
    mpa = case.mpa_per_bw
    state = "with necrosis" if case.necrotic else "intact"
    peak = f"{case.pmax_bw:.0f} m⁻²" + (f" ({case.pmax_bw * mpa:.2f} MPa)" if mpa else "")
    where = {"pole": "at the stress pole", "rim": "on the acetabular rim",
             "cap border": "on the border of the necrotic cap"}[case.peak_where]
    title = (
        f"Frontal section of the {case.side or 'right'} hip ({state}): peak contact stress "
        f"p_max/W_B = {peak} {where}, stress pole Θ = {_fmt_deg(case.theta_deg)}, "
        f"R/W_B = {case.R_bw:.2f} at ϑR = {_fmt_deg(math.degrees(case.theta_R))}, "
        f"ϑCE = {_fmt_deg(math.degrees(case.ce))}"
    )
    lateral_side = "right" if case.mirrored else "left"
    desc = (
        "Section through the centre of the femoral head in the frontal plane, seen from "
        f"the front (lateral on the {lateral_side}; {case.side_note}). The acetabular "
        "shell runs from the lateral rim over the roof to the medial rim; the orange band "
        "inside the head is the contact stress along the loaded arc."
    )
    if case.note:
        desc = f"{desc} Note: {case.note}" + (f" ({case.note_detail})." if case.note_detail
                                              else ".")

    # bottom band: legend, what the pole does, the side; notes wrap below
    foot: list[tuple[str, str]] = []
    if not case.in_wba:
        foot.append(("pole beyond the rim: peak on the rim", "state"))
    if case.pole_in_cap:
        foot.append(("pole inside the cap: peak on its border", "state"))
    foot.append((case.side_note, "side-note"))
    notes = _wrap(case.note, 38) if case.note else []
    n_legend = 2 if case.cap_centre is not None else 1
    legend_y = cy + Rp + 22
    H = legend_y + 10.5 * (n_legend - 1 + len(foot) + len(notes)) + 4

    svg = _Svg()
    svg.raw(
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W:.1f} {H:.1f}" '
        f'width="{W * 4 / 3:.1f}" height="{H * 4 / 3:.1f}" role="img" '
        f'aria-labelledby="{id_prefix}-title {id_prefix}-desc" '
        f'class="hip-frontal-section" data-side="{escape(case.side or "")}" '
        f'font-family="{escape(_FONT)}">'
    )
    svg.el("title", escape(title), id=f"{id_prefix}-title")
    svg.el("desc", escape(desc), id=f"{id_prefix}-desc")
    svg.raw(
        f'<defs><pattern id="{id_prefix}-hatch" patternUnits="userSpaceOnUse" width="3" '
        f'height="3" patternTransform="rotate(45)"><rect width="3" height="3" '
        f'fill="{CAP_COLOUR}" fill-opacity="0.35"/><line x1="0" y1="0" x2="0" y2="3" '
        f'stroke="{CAP_COLOUR}" stroke-width="1.1"/></pattern></defs>'
    )
    svg.el("rect", x=0, y=0, width=round(W, 2), height=round(H, 2), fill="#ffffff")

    # the frontal circle, lateral rim → roof → medial rim (α from the vertical, +lateral)
    alpha = np.linspace(case.ce, case.ce - math.pi, 721)
    plane = np.stack([-np.cos(alpha), np.zeros_like(alpha), -np.sin(alpha)], -1)
    p = _field(case, plane)

    # femoral head and acetabular shell
    svg.el("circle", cx=cx, cy=cy, r=Rp, fill="#f4efe6", stroke="#555", stroke_width=0.8,
           class_="articular-circle")
    svg.el("path", d=fr.band(shell_in, shell_out, case.ce, case.ce - math.pi),
           fill="#9fb4c7", stroke="#41586e", stroke_width=0.6, class_="acetabulum")

    # necrotic cap: its section (thick arc on the surface) and its projection (hatched)
    if case.cap_centre is not None:
        _draw_cap(svg, case, fr, Rp, id_prefix)

    # stress profile: depth ∝ p inwards from the surface
    depth = 0.52 * Rp / max(case.scale_bw, 1e-12)
    for i, j in _runs(p > 0):
        i0, j0 = max(i - 1, 0), min(j + 1, len(alpha))
        seg = alpha[i0:j0]
        inner = fr.at(seg, Rp - depth * p[i0:j0])
        outline = np.concatenate([fr.at(seg, Rp), inner[::-1]])
        svg.el("polygon", points=_pts(outline), fill=_PROFILE_COLOUR, fill_opacity=0.55,
               stroke="#b35c00", stroke_width=0.6, class_="stress-profile")

    # vertical through the centre, rim line and ϑCE
    svg.el("line", x1=cx, y1=cy - shell_out - 12, x2=cx, y2=cy + Rp + 10, stroke="#333",
           stroke_width=0.5, stroke_dasharray="3 2", class_="vertical")
    rim_end = fr.at(case.ce, shell_out + 14)
    svg.el("line", x1=cx, y1=cy, x2=rim_end[0], y2=rim_end[1], stroke="#41586e",
           stroke_width=0.5, stroke_dasharray="1.5 1.5")
    svg.el("path", d=fr.arc(shell_out + 10, 0.0, case.ce), fill="none",
           stroke="#41586e", stroke_width=0.6, class_="ce-angle")
    lab = fr.at(case.ce / 2, shell_out + 13)
    _text(svg, lab[0] + fr.dx(3 if case.ce >= 0 else -3), lab[1],
          f"ϑ_{{CE}} = {_fmt_deg(math.degrees(case.ce))}", size=_SYMBOL,
          anchor=fr.lateral_anchor(case.ce >= 0), cls="ce-label", fill="#2b3f52")

    # resultant force R on the head: from the centre, down and (normally) lateral
    tr = case.theta_R
    tip = fr.at(math.pi - tr, 0.74 * Rp)
    d = (tip - np.array([cx, cy])) / (0.74 * Rp)
    base = tip - 6.0 * d
    nrm = np.array([-d[1], d[0]])
    head = np.stack([tip, base + 2.6 * nrm, base - 2.6 * nrm])
    svg.raw('<g class="force-arrow">')
    svg.el("path", d=f"M {cx:.2f} {cy:.2f} L {base[0]:.2f} {base[1]:.2f}", stroke="#b2182b",
           stroke_width=1.6, fill="none")
    svg.el("polygon", points=_pts(head), fill="#b2182b")
    svg.raw("</g>")
    # ϑR between the downward vertical (α = π) and R (α = π − ϑR), label beside R
    svg.el("path", d=fr.arc(0.42 * Rp, math.pi, math.pi - tr), fill="none",
           stroke="#b2182b", stroke_width=0.5, class_="force-angle")
    lat = tr >= 0  # R leans laterally
    _text(svg, tip[0] + fr.dx(4 if lat else -4), tip[1] + 8, f"R/W_{{B}} = {case.R_bw:.2f}",
          anchor=fr.lateral_anchor(lat), size=_SYMBOL, cls="force-label", fill="#8c1020",
          weight="bold")
    rl = fr.at(math.pi - tr, 0.42 * Rp)
    _text(svg, rl[0] + fr.dx(5 if lat else -5), rl[1] + 4,
          f"ϑ_{{R}} = {_fmt_deg(math.degrees(tr))}", anchor=fr.lateral_anchor(lat),
          size=_SYMBOL, cls="force-angle-label", fill="#8c1020")

    # stress pole (its direction projected onto the frontal plane)
    a_pole = math.atan2(-case.pole[2], -case.pole[0])
    pp = fr.at(a_pole, Rp)
    svg.el("line", x1=cx, y1=cy, x2=pp[0], y2=pp[1], stroke="#333", stroke_width=0.5,
           stroke_dasharray="0.6 1.5")
    svg.raw('<g class="stress-pole">')
    svg.el("circle", cx=pp[0], cy=pp[1], r=2.6, fill="#ffffff", stroke="#111", stroke_width=1)
    svg.el("circle", cx=pp[0], cy=pp[1], r=0.9, fill="#111")
    svg.raw("</g>")
    svg.el("path", d=fr.arc(0.30 * Rp, 0.0, a_pole), fill="none", stroke="#111",
           stroke_width=0.5)
    pl = fr.at(a_pole / 2, 0.30 * Rp + 6)
    _text(svg, pl[0] + fr.dx(2 if a_pole >= 0 else -2), pl[1] + 3,
          f"Θ = {_fmt_deg(case.theta_deg)}", anchor=fr.lateral_anchor(a_pole >= 0),
          cls="pole-label")

    # p_max where it is (pole, rim or cap border), on the profile at the depth of p_max;
    # the label goes top medial (the loaded arc and its peak are lateral) with a leader
    a_peak = math.atan2(-case.peak[2], -case.peak[0])
    peak_lines = [f"p_{{max}}/W_{{B}} = {case.pmax_bw:.0f} m⁻²"]
    if mpa:
        peak_lines.append(f"p_{{max}} = {case.pmax_bw * mpa:.2f} MPa")
    medial_x = cx - fr.dx(cx - 3)  # the medial edge of the drawing
    anchor = "end" if medial_x > cx else "start"
    ty = 11.0
    mark = fr.at(a_peak, Rp - depth * case.pmax_bw)
    out = fr.at(a_peak, shell_out + 3)
    svg.raw('<g class="peak-marker">')
    svg.el("circle", cx=mark[0], cy=mark[1], r=1.6, fill="#7a3d00")
    svg.raw("</g>")
    lead_end = np.array([cx + fr.dx(-10), ty + 10.0 * len(peak_lines) - 5.0])
    svg.el("polyline", points=_pts(np.array([mark, out, lead_end])), fill="none",
           stroke="#b35c00", stroke_width=0.5, class_="peak-leader")
    spans = "".join(
        f'<tspan x="{medial_x:.2f}" dy="{0 if n == 0 else 10.5}">'
        f"{rich_text(s, _SYMBOL)}</tspan>"
        for n, s in enumerate(peak_lines)
    )
    svg.raw(
        f'<text class="peak-label" x="{medial_x:.2f}" y="{ty:.2f}" font-size="{_SYMBOL}" '
        f'text-anchor="{anchor}" font-weight="bold" fill="#7a3d00" '
        f'font-family="{escape(_FONT)}">{spans}</text>'
    )

    # orientation: lateral and medial on their sides at the height of the centre
    _text(svg, cx + fr.dx(-3), cy - shell_out - 5, "superior", anchor=fr.lateral_anchor(False),
          fill="#555", cls="orientation")
    lat_x = cx + fr.dx(cx - 2)
    _text(svg, lat_x, cy + Rp + 10, "lateral", anchor="start" if lat_x < cx else "end",
          fill="#555", cls="orientation")
    _text(svg, medial_x + fr.dx(1), cy + Rp + 10, "medial",
          anchor="start" if medial_x < cx else "end", fill="#555", cls="orientation")

    # legend and notes
    x0 = 3.0
    legend = [(f'fill="{_PROFILE_COLOUR}" fill-opacity="0.55" stroke="#b35c00"',
               "contact stress p")]
    if case.cap_centre is not None:
        legend.append((f'fill="url(#{id_prefix}-hatch)" stroke="{CAP_COLOUR}"',
                       "necrotic cap (p = 0)"))
    y = legend_y
    for paint, label in legend:
        svg.raw(f'<rect x="{x0:.1f}" y="{y - 6:.1f}" width="9" height="6" '
                f'stroke-width="0.5" {paint}/>')
        _text(svg, x0 + 12, y, label, size=_SMALL, anchor="start", cls="legend")
        y += 10.5
    y -= 10.5
    for s, cls in foot:
        y += 10.5
        _text(svg, x0, y, s, size=_SMALL, anchor="start", cls=cls, fill="#333")
    if notes:
        spans = "".join(f'<tspan x="{x0:.2f}" dy="{0 if i == 0 else 10.5}">{escape(s)}</tspan>'
                        for i, s in enumerate(notes))
        svg.raw(f'<text class="note" x="{x0:.2f}" y="{y + 10.5:.2f}" font-size="{_SMALL}" '
                f'fill="#9a1b1b" font-family="{escape(_FONT)}">{spans}</text>')
    svg.raw("</svg>")
    return "".join(svg.parts)


def _wrap(note: str, width: int) -> list[str]:
    words, lines, cur = note.split(), [], ""
    for w in words:
        if cur and len(cur) + 1 + len(w) > width:
            lines.append(cur)
            cur = w
        else:
            cur = f"{cur} {w}".strip()
    lines.append(cur)
    return lines[:4]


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


def _draw_cap(svg: _Svg, case: _Case, fr: _Frame, Rp: float, prefix: str) -> None:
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
    hull = _convex_hull(fr.model(proj, Rp))
    svg.raw('<g class="necrotic-cap">')
    svg.el("polygon", points=_pts(hull), fill=f"url(#{prefix}-hatch)", stroke=CAP_COLOUR,
           stroke_width=0.5, stroke_dasharray="1.5 1")
    for i, j in _runs(inside):
        pts = fr.model(circle[i:j], Rp)
        svg.el("polyline", points=_pts(pts), fill="none", stroke="#c0262f", stroke_width=2.2,
               stroke_linecap="round")
    svg.raw("</g>")
