"""Figures of an analysis: one plotting module for the result page, the report and docs.

Every function is a pure function of the stored ``inputs`` (the :class:`HipInputs` or
:class:`ForceInputs` dict, clinician's units) and ``results`` (the JSON contract of
:func:`app.services.compute.compute`), so the web page, the printed/PDF report, the
model documentation and batch studies draw the same picture from the same record.

Drawing conventions (the same in every figure):

- seen from the front of the patient, as on an AP radiograph of a right hip: **lateral on
  the left, medial on the right, superior at the top**; the top view looks down from
  above with lateral on the left and medial on the right, which puts posterior at the
  top and anterior at the bottom (a true view from above, not a mirror image);
- model frame of ``hipmodel`` (x down, y posterior, z medial): screen right = +z,
  screen down = +x in the frontal plane;
- stresses normalised to body weight, p/W_B [m⁻²], or in MPa when the weight is known;
  the zero-stress part of the sphere is neutral grey and the necrotic cap is hatched.

The stress field is the one of :func:`hipmodel.stress.stress_field` (the same function
the 3D viewer colours its mesh with), evaluated on points of the unit sphere.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from html import escape
from typing import Any

import numpy as np
from matplotlib import colormaps, rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch
from numpy.typing import NDArray

from hipmodel.geometry import acetabular_frame, anatomical_to_model, unit_from_angles
from hipmodel.stress import contact_stress_frontal, stress_field

__all__ = [
    "COLORMAP",
    "ZERO_STRESS_COLOUR",
    "CAP_COLOUR",
    "frontal_section_svg",
    "stress_map_figure",
    "stress_map_png",
    "stress_map_svg",
    "project_to_view",
    "png_data_uri",
    "ce_sweep_figure",
    "gradient_sweep_figure",
    "figure_bytes",
    "optimisation_figure",
    "optimisation_svg",
]

FloatArray = NDArray[np.float64]

#: Perceptually uniform colour map of the stress maps (top of scale = yellow).
COLORMAP = "viridis"
#: Neutral grey of the unloaded (zero-stress) surface (the 3D viewer's ``ZERO_COLOUR``).
ZERO_STRESS_COLOUR = "#a5a5a5"
#: Colour of the necrotic cap (hatched here; the 3D viewer's ``CAP_COLOUR``): a red that
#: viridis never produces, so it is never read as a stress.
CAP_COLOUR = "#d73027"
#: Colour of the stress profile in the frontal section.
_PROFILE_COLOUR = "#f0a030"
_FONT = "DejaVu Sans, Verdana, Arial, sans-serif"

# Matplotlib keeps module-level caches (fonts, mathtext); serialise rendering so the
# figures are safe to build from the web server's worker threads.
_RENDER_LOCK = threading.RLock()


# --------------------------------------------------------------------------- case data


@dataclass(frozen=True)
class _Case:
    """Everything a figure needs, in the units of the drawing."""

    ce: float  # centre-edge angle ϑCE [rad]
    r_mm: float  # head radius [mm]
    R_bw: float  # |R|/W_B
    theta_R: float  # inclination of R from the vertical, positive laterally [rad]
    R_vec: FloatArray  # R/W_B, model frame
    pole: FloatArray  # unit pole, model frame
    p0_bw: float  # p0/W_B [m⁻²]
    pmax_bw: float  # p_max/W_B [m⁻²]
    theta_deg: float  # signed pole angle Θ, positive lateral [deg]
    in_wba: bool  # pole on the acetabular hemisphere
    weight_n: float | None  # body weight W_B [N]
    cap_centre: FloatArray | None  # unit centre of the necrotic cap, model frame
    cap_radius: float  # angular radius of the cap [rad]
    necrotic: bool  # stress of the necrotic hip drawn
    pole_in_cap: bool
    note: str | None  # why the intact hip is drawn although necrosis was asked for
    note_detail: str | None  # the model's explanation, for the SVG description
    scale_bw: float  # p/W_B drawn at full scale [m⁻²]

    @property
    def axis(self) -> FloatArray:
        return np.asarray(acetabular_frame(self.ce)[2])

    @property
    def mpa_per_bw(self) -> float | None:
        """Factor from p/W_B [m⁻²] to MPa, or None without a body weight."""
        return None if self.weight_n is None else self.weight_n / 1e6


def _weight(results: Mapping[str, Any]) -> float | None:
    w = results.get("body_weight_n")
    if w is not None:
        return float(w)
    s = results.get("stress") or {}
    if s.get("pmax_mpa") is not None and s.get("pmax_bw"):
        return float(s["pmax_mpa"]) * 1e6 / float(s["pmax_bw"])
    return None


def _cap(inputs: Mapping[str, Any]) -> tuple[FloatArray | None, float]:
    n = inputs.get("necrosis")
    if not n:
        return None, 0.0
    centre = anatomical_to_model(
        unit_from_angles(math.radians(float(n["theta_deg"])), math.radians(float(n["phi_deg"])))
    )
    return np.asarray(centre, dtype=float), math.radians(float(n["size_deg"]))


def _valid_necrosis(results: Mapping[str, Any]) -> Mapping[str, Any] | None:
    nec = results.get("necrosis_stress")
    if nec and nec.get("valid") and nec.get("pole_vector") is not None:
        return nec
    return None


def _case(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    with_necrosis: bool,
    scale_bw: float | None = None,
) -> _Case:
    force = results["force"]
    stress = results["stress"]
    cap_centre, cap_radius = _cap(inputs)
    nec = _valid_necrosis(results)
    note = detail = None
    block = stress
    if with_necrosis:
        if cap_centre is None:
            note = "no necrosis was entered: intact hip shown"
        elif nec is None:
            note = "necrosis outside the model's validity: intact hip shown"
            detail = (results.get("necrosis_stress") or {}).get("message")
        else:
            block = nec
    necrotic = block is not stress
    if scale_bw is None:
        scale_bw = float(stress["pmax_bw"])
        if nec is not None:
            # intact and necrotic drawings of one record share the scale (side by side)
            scale_bw = max(scale_bw, float(nec["pmax_bw"]))
    return _Case(
        ce=math.radians(float(inputs["ce_deg"])),
        r_mm=float(inputs["r_mm"]),
        R_bw=float(force["R_bw"]),
        theta_R=math.radians(float(force["theta_R_deg"])),
        R_vec=np.asarray(force.get("R_components_bw") or [0.0, 0.0, 0.0], dtype=float),
        pole=np.asarray(block["pole_vector"], dtype=float),
        p0_bw=float(block["p0_bw"]),
        pmax_bw=float(block["pmax_bw"]),
        theta_deg=float(block["pole_theta_deg"]),
        in_wba=bool(block.get("pole_in_weight_bearing_area", True)),
        weight_n=_weight(results),
        cap_centre=cap_centre if necrotic else None,
        cap_radius=cap_radius if necrotic else 0.0,
        necrotic=necrotic,
        pole_in_cap=bool(block.get("pole_in_cap", False)) if necrotic else False,
        note=note,
        note_detail=detail,
        scale_bw=float(scale_bw),
    )


def _field(case: _Case, points: FloatArray) -> FloatArray:
    """p/W_B [m⁻²] at unit ``points`` (model frame), exactly as the 3D viewer."""
    return stress_field(
        points,
        case.pole,
        case.p0_bw,
        case.axis,
        cap_centre=case.cap_centre,
        cap_radius=case.cap_radius,
    )


def _fmt_deg(v: float) -> str:
    return f"{v:.1f}°".replace("-", "−")


# ------------------------------------------------------------------ frontal section SVG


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


# ----------------------------------------------------------------------- stress maps


def project_to_view(points: Any, view: str) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Screen coordinates of unit model-frame vectors in a stress-map view.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Unit vectors, model frame (x down, y posterior, z medial).
    view : {"top", "frontal"}
        ``"top"``: seen from above, horizontal = medial (right), vertical = posterior
        (up). ``"frontal"``: seen from the front, horizontal = medial (right), vertical =
        superior (up).

    Returns
    -------
    h, v : ndarray
        Screen coordinates in units of the head radius.
    visible : ndarray of bool
        Whether the point lies on the hemisphere facing the viewer.
    """
    u = np.asarray(points, dtype=float)
    if view == "top":
        return u[..., 2], u[..., 1], u[..., 0] <= 1e-9
    if view == "frontal":
        return u[..., 2], -u[..., 0], u[..., 1] <= 1e-9
    raise ValueError(f"view must be 'top' or 'frontal', {view!r} was given")


def _view_grid(view: str, n: int) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Pixel-centred grid on [-1, 1]² and the visible sphere points behind it."""
    g = np.linspace(-1.0, 1.0, n)
    hh, vv = np.meshgrid(g, g)  # row 0 = bottom (imshow origin="lower")
    rho2 = hh**2 + vv**2
    disc = rho2 <= 1.0
    depth = np.sqrt(np.clip(1.0 - rho2, 0.0, None))
    if view == "top":
        pts = np.stack([-depth, vv, hh], -1)  # upper hemisphere, x < 0
    elif view == "frontal":
        pts = np.stack([-vv, -depth, hh], -1)  # anterior hemisphere, y < 0
    else:
        raise ValueError(f"view must be 'top' or 'frontal', {view!r} was given")
    return hh, vv, pts, disc


_VIEW_LABELS = {
    "top": ("from above", {"right": "medial", "left": "lateral", "top": "posterior",
                           "bottom": "anterior"}),
    "frontal": ("from the front", {"right": "medial", "left": "lateral", "top": "superior",
                                   "bottom": "inferior"}),
}


def stress_map_figure(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    view: str = "top",
    with_necrosis: bool = False,
    dpi: int = 150,
    vmax: float | None = None,
    resolution: int | None = None,
) -> Figure:
    """Contact-stress map on the articular sphere as a matplotlib figure (Agg canvas).

    Parameters
    ----------
    inputs, results : mapping
        Stored inputs and results, as for :func:`frontal_section_svg`.
    view : {"top", "frontal"}, optional
        Orthographic view from above (upper hemisphere) or from the front (anterior
        hemisphere); lateral on the left in both.
    with_necrosis : bool, optional
        Map the stress of the hip with its necrotic cap (hatched); falls back to the
        intact hip, with a note in the title, when that result is not valid.
    dpi : int, optional
        Resolution of the figure [dots per inch].
    vmax : float, optional
        Top of the colour scale in the displayed unit (MPa with a body weight, else
        p/W_B [m⁻²]); default the peak stress of the mapped case, so the pole has the
        top colour. Give a fixed value to compare patients.
    resolution : int, optional
        Grid points across the sphere's diameter; default about one per pixel.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot; ``fig.axes[0]`` is the map in head-radius units
        (:func:`project_to_view` gives a point's position), ``fig.axes[1]`` the colour bar.

    Notes
    -----
    Each grid point is the point of the unit sphere seen behind it (orthographic
    back-projection), so the map shows :func:`hipmodel.stress.stress_field` exactly at
    the pixels instead of interpolating a ϑ/φ grid. The view from above shows the upper
    hemisphere only; with a medial pole (Θ < 0) a thin medial strip of the loaded area
    below the equator is hidden. Build and render under one thread at a time
    (:func:`stress_map_png` does so).
    """
    case = _case(inputs, results, with_necrosis)
    if resolution is None:
        # the disc is 2/2.56 of an axes 0.70 × 5.2 in wide: one grid point per pixel
        resolution = max(64, int(round(2 / 2.56 * 0.70 * 5.2 * dpi)))
    hh, vv, pts, disc = _view_grid(view, resolution)
    p_bw = _field(case, pts.reshape(-1, 3)).reshape(hh.shape)
    factor = case.mpa_per_bw or 1.0
    unit = "MPa" if case.mpa_per_bw else "m$^{-2}$"
    qty = "$p$" if case.mpa_per_bw else "$p/W_\\mathrm{B}$"
    p = p_bw * factor
    top = float(vmax) if vmax is not None else case.pmax_bw * factor
    top = top if top > 0 else 1.0
    norm = Normalize(0.0, top)
    cmap = colormaps[COLORMAP]

    fig = Figure(figsize=(5.2, 4.4), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.04, 0.10, 0.70, 0.80))
    ax.set_aspect("equal")
    ax.set_xlim(-1.28, 1.28)
    ax.set_ylim(-1.28, 1.28)
    ax.axis("off")
    ax.add_patch(Circle((0, 0), 1.0, facecolor=ZERO_STRESS_COLOUR, edgecolor="none", zorder=0))
    loaded = np.ma.masked_where(~disc | (p_bw <= 0.0), p)
    im = ax.imshow(loaded, origin="lower", extent=(-1, 1, -1, 1), cmap=cmap, norm=norm,
                   interpolation="nearest", zorder=1)
    im.set_clip_path(Circle((0, 0), 1.0, transform=ax.transData))
    inside_disc = np.where(disc, 1.0, np.nan)
    # acetabular rim and iso-stress lines
    a_dot = (pts @ case.axis) * inside_disc
    ax.contour(hh, vv, a_dot, levels=[0.0], colors="#202020", linewidths=1.3, zorder=3)
    levels = [f * top for f in (0.25, 0.5, 0.75)]
    ax.contour(hh, vv, np.where(disc & (p_bw > 0), p, np.nan), levels=levels,
               colors="white", linewidths=0.6, alpha=0.7, zorder=3)
    handles = [Patch(facecolor=ZERO_STRESS_COLOUR, edgecolor="#666", label="not loaded (p = 0)")]
    if case.cap_centre is not None:
        cap = ((pts @ case.cap_centre) > math.cos(case.cap_radius)) & disc
        if np.any(cap):
            ax.contourf(hh, vv, np.where(disc, cap.astype(float), np.nan), levels=[0.5, 1.5],
                        colors=[CAP_COLOUR], hatches=["///"], zorder=2)
            ax.contour(hh, vv, np.where(disc, cap.astype(float), np.nan), levels=[0.5],
                       colors="#a01c24", linewidths=1.0, zorder=3)
        handles.append(Patch(facecolor=CAP_COLOUR, hatch="///", edgecolor="#a01c24",
                             label="necrotic cap (p = 0)"))
    ax.add_patch(Circle((0, 0), 1.0, facecolor="none", edgecolor="#444", linewidth=1.0,
                        zorder=4))
    # stress pole (ring, so the pole's own colour stays visible)
    ph, pv, pvis = project_to_view(case.pole, view)
    if bool(pvis):
        ax.plot([float(ph)], [float(pv)], marker="o", markersize=10, markerfacecolor="none",
                markeredgecolor="black", markeredgewidth=1.6, zorder=5)
        # label towards the centre when the pole is near the outline (frontal view)
        rho = math.hypot(float(ph), float(pv))
        off = (0.0, 12.0) if rho < 0.6 else (-22.0 * float(ph) / rho, -22.0 * float(pv) / rho)
        ax.annotate(f"pole, Θ = {_fmt_deg(case.theta_deg)}", (float(ph), float(pv)),
                    xytext=off, textcoords="offset points", ha="center", va="center",
                    fontsize=8,
                    zorder=6, bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none",
                                    "alpha": 0.8})
    else:
        ax.text(-1.25, -1.25, f"stress pole (Θ = {_fmt_deg(case.theta_deg)}) on the far side",
                fontsize=7, color="#333", ha="left", va="bottom")
    name, lab = _VIEW_LABELS[view]
    kw: dict[str, Any] = {"fontsize": 9, "color": "#333"}
    ax.text(1.06, 0, lab["right"], ha="left", va="center", rotation=90, **kw)
    ax.text(-1.06, 0, lab["left"], ha="right", va="center", rotation=90, **kw)
    ax.text(0, 1.06, lab["top"], ha="center", va="bottom", **kw)
    ax.text(0, -1.06, lab["bottom"], ha="center", va="top", **kw)
    state = "with necrosis" if case.necrotic else "intact"
    title = f"Contact stress, view {name} ({state})"
    fig.text(0.39, 0.955, title, ha="center", va="center", fontsize=10)
    peak = (f"$p_\\max$ = {case.pmax_bw * factor:.2f} MPa" if case.mpa_per_bw
            else f"$p_\\max/W_\\mathrm{{B}}$ = {case.pmax_bw:.0f} m$^{{-2}}$")
    fig.text(0.39, 0.915, peak, ha="center", va="center", fontsize=8, color="#333")
    if case.note:
        fig.text(0.39, 0.885, case.note, ha="center", va="center", fontsize=7,
                 color="#9a1b1b")
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, -0.06), ncol=2,
              fontsize=7, frameon=False)
    cax = fig.add_axes((0.80, 0.16, 0.04, 0.68))
    cb = fig.colorbar(im, cax=cax)
    cb.set_label(f"{qty} [{unit}]", fontsize=9)
    cb.ax.tick_params(labelsize=8)
    return fig


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """Render a figure to ``png`` or ``svg`` bytes (Agg / SVG backend, no pyplot)."""
    buf = io.BytesIO()
    with _RENDER_LOCK, rc_context({"svg.hashsalt": "hipstress"}):
        # fixed hash salt and no date: the same record gives byte-identical files
        # PNG at zlib level 1: a third of the encoding time; the pictures go into data
        # URIs and PDFs (which WeasyPrint re-compresses), so the larger file costs little.
        extra: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(buf, format=fmt, dpi=fig.dpi, facecolor="white",
                    metadata={"Software": None} if fmt == "png" else {"Date": None}, **extra)
    return buf.getvalue()


def stress_map_png(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    view: str = "top",
    with_necrosis: bool = False,
    dpi: int = 150,
    vmax: float | None = None,
) -> bytes:
    """Static map of the contact stress on the articular sphere, as PNG bytes.

    See :func:`stress_map_figure` for the parameters. 5.2 × 4.4 in at ``dpi``.
    """
    with _RENDER_LOCK:
        fig = stress_map_figure(inputs, results, view=view, with_necrosis=with_necrosis,
                                dpi=dpi, vmax=vmax)
    return figure_bytes(fig, "png")


def stress_map_svg(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    view: str = "top",
    with_necrosis: bool = False,
    vmax: float | None = None,
) -> str:
    """The stress map of :func:`stress_map_png` as an SVG document string (the map
    itself is an embedded raster, labels and lines are vectors)."""
    with _RENDER_LOCK:
        fig = stress_map_figure(inputs, results, view=view, with_necrosis=with_necrosis,
                                dpi=100, vmax=vmax)
    return figure_bytes(fig, "svg").decode("utf-8")


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` URI for embedding a PNG in HTML or a PDF."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


# ------------------------------------------------------------------- parameter sweeps


@dataclass(frozen=True)
class _SweepCase:
    label: str
    force_bw: float
    theta_r_deg: float
    r_mm: float


def _sweep_cases(cases: Sequence[Mapping[str, Any]] | None) -> list[_SweepCase]:
    if cases is None:
        cases = [
            {"label": "reference pelvis (R/W_B 2.348, ϑR 9.13°, r 25 mm)",
             "force_bw": 2.348, "theta_r_deg": 9.13, "r_mm": 25.0},
        ]
    return [_SweepCase(str(c["label"]), float(c["force_bw"]), float(c["theta_r_deg"]),
                       float(c["r_mm"])) for c in cases]


def _sweep(c: _SweepCase, ce_deg: FloatArray) -> Any:
    return contact_stress_frontal(c.force_bw, math.radians(c.theta_r_deg), np.radians(ce_deg),
                                  c.r_mm * 1e-3, strict=False)


def ce_sweep_figure(
    cases: Sequence[Mapping[str, Any]] | None = None,
    ce_deg: Any = None,
    *,
    dpi: int = 120,
) -> Figure:
    """Peak stress p_max/W_B and pole angle Θ against the centre-edge angle ϑCE.

    Parameters
    ----------
    cases : sequence of mapping, optional
        Forces to sweep, each ``{"label", "force_bw" [W_B], "theta_r_deg" [deg],
        "r_mm" [mm]}``; default the reference pelvis (R/W_B 2.348, ϑR 9.13°, r 25 mm).
    ce_deg : array_like, optional
        Centre-edge angles [deg], default −10…60°. Where ϑCE + ϑR ≤ 0 the model has no
        solution and the curve is left out.
    dpi : int, optional
        Figure resolution [dots per inch].

    Returns
    -------
    matplotlib.figure.Figure
    """
    ce = np.linspace(-10.0, 60.0, 281) if ce_deg is None else np.asarray(ce_deg, dtype=float)
    fig = Figure(figsize=(6.4, 5.2), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for i, c in enumerate(_sweep_cases(cases)):
        s = _sweep(c, ce)
        colour = colormaps["viridis"](0.15 + 0.6 * i)
        ax1.plot(ce, s.p_max, color=colour, label=c.label)
        ax2.plot(ce, np.degrees(s.pole_theta), color=colour, label=c.label)
    ax2.plot(ce, ce, color="#777", linestyle="--", linewidth=1)
    ax2.text(ce[-1], ce[-1] - 9, "lateral rim (Θ = ϑCE)", color="#555", ha="right", va="top",
             fontsize=8)
    ax1.set_yscale("log")
    ax1.set_ylim(1e3, 1e5)
    ax1.axhline(2912.5, color="#b2182b", linestyle=":", linewidth=1)
    ax1.text(ce[-1], 2912.5, "2 MPa at 70 kg", color="#b2182b", ha="right", va="bottom",
             fontsize=8)
    for a in (ax1, ax2):
        a.axvspan(ce[0], 20.0, color="#f4d6d6", alpha=0.5, zorder=0, lw=0)
    ax1.text(0.01, 0.04, "dysplastic (ϑCE < 20°)", transform=ax1.transAxes, fontsize=8,
             color="#8c1020")
    ax1.set_ylabel("$p_\\max/W_\\mathrm{B}$ [m$^{-2}$]")
    ax2.set_ylabel("pole angle Θ [deg]")
    ax2.set_xlabel("centre-edge angle ϑCE [deg]")
    ax1.legend(fontsize=8, loc="upper right")
    for a in (ax1, ax2):
        a.grid(True, alpha=0.3)
    fig.suptitle("Contact stress against lateral coverage (frontal-plane model)", fontsize=10)
    fig.tight_layout()
    return fig


def gradient_sweep_figure(
    cases: Sequence[Mapping[str, Any]] | None = None,
    ce_deg: Any = None,
    *,
    dpi: int = 120,
) -> Figure:
    """Stress-gradient index G_p/W_B at the lateral rim against ϑCE.

    G_p/W_B changes sign where the stress pole crosses the lateral rim (Θ = ϑCE):
    positive (pole outside the weight-bearing area, dysplastic) below that angle.
    Parameters as for :func:`ce_sweep_figure`.
    """
    ce = np.linspace(-10.0, 60.0, 281) if ce_deg is None else np.asarray(ce_deg, dtype=float)
    fig = Figure(figsize=(6.4, 3.6), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    for i, c in enumerate(_sweep_cases(cases)):
        s = _sweep(c, ce)
        colour = colormaps["viridis"](0.15 + 0.6 * i)
        gp = np.asarray(s.gradient_index) / 1e5
        ax.plot(ce, gp, color=colour, label=c.label)
        crossing = _zero_crossing(ce, gp)
        if crossing is not None:
            ax.plot([crossing], [0.0], marker="o", color=colour)
            ax.annotate(f"pole at the rim, ϑCE = {crossing:.1f}°", (crossing, 0.0),
                        xytext=(10, 18 + 16 * i), textcoords="offset points", fontsize=8,
                        color=colour, arrowprops={"arrowstyle": "-", "color": colour})
    ax.axhline(0.0, color="#333", linewidth=0.8)
    ax.set_ylim(-2.0, 8.0)
    ax.set_xlabel("centre-edge angle ϑCE [deg]")
    ax.set_ylabel("$G_p/W_\\mathrm{B}$ [$10^5$ m$^{-3}$]")
    ax.text(ce[-1], 7.6, "$G_p > 0$: pole outside the weight-bearing area", ha="right",
            va="top", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="center right")
    fig.tight_layout()
    return fig


def _zero_crossing(x: FloatArray, y: FloatArray) -> float | None:
    ok = np.isfinite(y)
    x, y = x[ok], y[ok]
    idx = np.flatnonzero(np.sign(y[:-1]) * np.sign(y[1:]) < 0)
    if idx.size == 0:
        return None
    i = int(idx[0])
    return float(x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i]))


# ------------------------------------------------------------ static optimisation


def optimisation_figure(
    labels: Sequence[str],
    R_bw: Sequence[float],
    activations: Any,
    muscle_names: Sequence[str],
    *,
    published_R_bw: Sequence[float | None] | None = None,
    highlight: int | None = None,
    title: str = "",
    dpi: int = 100,
) -> Figure:
    """Hip force and muscle activation pattern of every optimisation criterion.

    Parameters
    ----------
    labels : sequence of str
        Criterion names, one per row.
    R_bw : sequence of float
        |R|/W_B per criterion [1]; NaN where the solve failed.
    activations : array_like, shape (criteria, muscles)
        σ_i/σ_max [1]; NaN rows for failed solves.
    muscle_names : sequence of str
    published_R_bw : sequence, optional
        Published |R|/W_B per criterion (None where there is none), drawn as markers.
    highlight : int, optional
        Row to mark (the criterion shown in detail).
    title : str, optional
    dpi : int, optional

    Returns
    -------
    matplotlib.figure.Figure
        Left: bars of |R|/W_B; right: activation heat map (criteria × muscles).
    """
    act = np.asarray(activations, dtype=float)
    n, m = act.shape
    R = np.asarray(R_bw, dtype=float)
    map_width = max(4.0, 0.26 * m)  # [in]: room for the muscle names
    fig = Figure(figsize=(4.0 + map_width, 2.4 + 0.24 * n), dpi=dpi, facecolor="white",
                 layout="constrained")
    FigureCanvasAgg(fig)
    gs = fig.add_gridspec(1, 3, width_ratios=[3.0, map_width, 0.15])
    ax_r = fig.add_subplot(gs[0, 0])
    ax_a = fig.add_subplot(gs[0, 1], sharey=ax_r)
    cax = fig.add_subplot(gs[0, 2])
    y = np.arange(n)
    colours = [colormaps[COLORMAP](0.35)] * n
    if highlight is not None and 0 <= highlight < n:
        colours[highlight] = colormaps[COLORMAP](0.85)
    # A criterion far off the others (My(F/Mmax) on 27 muscles gives ~40 W_B) would
    # flatten every other bar: the axis stops at 6 W_B and longer bars carry their value.
    finite = R[np.isfinite(R)]
    xmax = min(6.0, max(3.0, float(finite.max()) * 1.12)) if finite.size else 3.0
    ax_r.barh(y, np.clip(np.nan_to_num(R), 0.0, xmax), color=colours, height=0.7)
    for i, v in enumerate(R):
        if not np.isfinite(v):
            ax_r.text(0.05, i, "no solution", va="center", fontsize=7, color="#b2182b")
        elif v > xmax:
            ax_r.text(xmax * 0.98, i, f"{v:.1f} ▸", va="center", ha="right", fontsize=7,
                      color="white")
        else:
            ax_r.text(v + xmax * 0.01, i, f"{v:.2f}", va="center", fontsize=6.5,
                      color="#333")
    if published_R_bw is not None:
        pub = [(i, v) for i, v in enumerate(published_R_bw) if v is not None]
        if pub:
            ax_r.plot([v for _, v in pub], [i for i, _ in pub], "k|", markersize=11,
                      markeredgewidth=2, label="published (Daniel 2004)")
            ax_r.legend(fontsize=7, loc="upper right")
    ax_r.set_yticks(y, list(labels), fontsize=8)
    ax_r.invert_yaxis()
    ax_r.set_xlim(0, xmax)
    ax_r.set_xlabel("$|R|/W_\\mathrm{B}$ [1]", fontsize=9)
    ax_r.grid(True, axis="x", alpha=0.3)
    ax_r.tick_params(axis="x", labelsize=8)
    cmap = colormaps[COLORMAP].copy()
    cmap.set_bad(ZERO_STRESS_COLOUR)
    im = ax_a.imshow(np.ma.masked_invalid(act), aspect="auto", cmap=cmap, vmin=0.0, vmax=1.0,
                     interpolation="nearest")
    ax_a.set_xticks(np.arange(m), list(muscle_names), rotation=90, fontsize=7)
    ax_a.tick_params(axis="y", labelleft=False)
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("activation σ/σ_max [1]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def optimisation_svg(*args: Any, **kwargs: Any) -> str:
    """:func:`optimisation_figure` as an SVG document string."""
    with _RENDER_LOCK:
        fig = optimisation_figure(*args, **kwargs)
    return figure_bytes(fig, "svg").decode("utf-8")
