"""Stress maps: the contact stress on the articular sphere seen from above or the front
(matplotlib, orthographic back-projection of every pixel).

The figure is drawn at the size the report prints it (:data:`WIDTH_IN` wide), so its font
sizes are the printed sizes in points; none is below
:data:`app.figures.common.MIN_TEXT_PT` (mathtext subscripts are 0.7 of their text, so
texts with subscripts are set at :data:`_SYMBOL_PT`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from numpy.typing import NDArray

from app.figures.common import (
    _RENDER_LOCK,
    CAP_COLOUR,
    COLORMAP,
    ZERO_STRESS_COLOUR,
    FloatArray,
    _case,
    _field,
    _fmt_deg,
    figure_bytes,
)

#: Size of a map as the report prints it [in] (58 mm wide).
WIDTH_IN, HEIGHT_IN = 58.0 / 25.4, 2.35
_TEXT_PT = 7.5  # labels, legend, notes [pt]
_SYMBOL_PT = 10.5  # texts with mathtext subscripts (0.7 × 10.5 = 7.35 pt) [pt]
_AX = (0.0, 0.175, 0.70, 0.655)  # map axes in figure fractions (left, bottom, w, h)


def project_to_view(
    points: Any, view: str, *, side: str | None = None
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Screen coordinates of unit model-frame vectors in a stress-map view.

    Parameters
    ----------
    points : array_like, shape (..., 3)
        Unit vectors, model frame (x down, y posterior, z medial).
    view : {"top", "frontal"}
        ``"top"``: seen from above, horizontal = medial (right), vertical = posterior
        (up). ``"frontal"``: seen from the front, horizontal = medial (right), vertical =
        superior (up).
    side : {"left", "right"} or None, optional
        A left hip is mirrored left–right: medial on the left, lateral on the right.

    Returns
    -------
    h, v : ndarray
        Screen coordinates in units of the head radius.
    visible : ndarray of bool
        Whether the point lies on the hemisphere facing the viewer.
    """
    u = np.asarray(points, dtype=float)
    s = -1.0 if side == "left" else 1.0
    if view == "top":
        return s * u[..., 2], u[..., 1], u[..., 0] <= 1e-9
    if view == "frontal":
        return s * u[..., 2], -u[..., 0], u[..., 1] <= 1e-9
    raise ValueError(f"view must be 'top' or 'frontal', {view!r} was given")


def _view_grid(
    view: str, n: int, mirrored: bool = False
) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """Pixel-centred grid on [-1, 1]² and the visible sphere points behind it."""
    g = np.linspace(-1.0, 1.0, n)
    hh, vv = np.meshgrid(g, g)  # row 0 = bottom (imshow origin="lower")
    rho2 = hh**2 + vv**2
    disc = rho2 <= 1.0
    depth = np.sqrt(np.clip(1.0 - rho2, 0.0, None))
    zz = -hh if mirrored else hh
    if view == "top":
        pts = np.stack([-depth, vv, zz], -1)  # upper hemisphere, x < 0
    elif view == "frontal":
        pts = np.stack([-vv, -depth, zz], -1)  # anterior hemisphere, y < 0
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
    side: str | None = None,
) -> Figure:
    """Contact-stress map on the articular sphere as a matplotlib figure (Agg canvas).

    Parameters
    ----------
    inputs, results : mapping
        Stored inputs and results, as for :func:`frontal_section_svg`.
    view : {"top", "frontal"}, optional
        Orthographic view from above (upper hemisphere) or from the front (anterior
        hemisphere); lateral on the left in both for a right hip.
    with_necrosis : bool, optional
        Map the stress of the hip with its necrotic cap (hatched); falls back to the
        intact hip, with a note in the title, when that result is not valid.
    dpi : int, optional
        Resolution of the figure [dots per inch].
    vmax : float, optional
        Top of the colour scale in the displayed unit (MPa with a body weight, else
        p/W_B [m⁻²]); default the peak stress of the mapped case, so the peak has the
        top colour. Give a fixed value to compare patients.
    resolution : int, optional
        Grid points across the sphere's diameter; default about one per pixel.
    side : {"left", "right"} or None, optional
        A left hip is mirrored left–right (lateral on the right); None (not recorded)
        draws the right-hip convention and says so.

    Returns
    -------
    matplotlib.figure.Figure
        Not attached to pyplot, :data:`WIDTH_IN` × :data:`HEIGHT_IN` in;
        ``fig.axes[0]`` is the map in head-radius units (:func:`project_to_view` gives a
        point's position), ``fig.axes[1]`` the colour bar; ``fig.texts`` are the title,
        the peak stress, the note (if any) and the side.

    Notes
    -----
    Each grid point is the point of the unit sphere seen behind it (orthographic
    back-projection), so the map shows :func:`hipmodel.stress.stress_field` exactly at
    the pixels instead of interpolating a ϑ/φ grid. The view from above shows the upper
    hemisphere only; with a medial pole (Θ < 0) a thin medial strip of the loaded area
    below the equator is hidden. The ring marks the stress pole, the diamond the peak
    p_max (:func:`hipmodel.peak.peak_location`: the pole, or the rim, or the border of
    the necrotic cap). Build and render under one thread at a time
    (:func:`stress_map_png` does so).
    """
    case = _case(inputs, results, with_necrosis, side=side)
    if resolution is None:
        # the disc is 2/2.56 of the map axes: one grid point per pixel
        resolution = max(64, int(round(2 / 2.56 * _AX[2] * WIDTH_IN * dpi)))
    hh, vv, pts, disc = _view_grid(view, resolution, case.mirrored)
    p_bw = _field(case, pts.reshape(-1, 3)).reshape(hh.shape)
    factor = case.mpa_per_bw or 1.0
    unit = "MPa" if case.mpa_per_bw else "m⁻²"
    qty = "$p$" if case.mpa_per_bw else "$p/W_\\mathrm{B}$"
    p = p_bw * factor
    top = float(vmax) if vmax is not None else case.pmax_bw * factor
    top = top if top > 0 else 1.0
    norm = Normalize(0.0, top)
    cmap = colormaps[COLORMAP]

    fig = Figure(figsize=(WIDTH_IN, HEIGHT_IN), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_axes(_AX)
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
    ax.contour(hh, vv, a_dot, levels=[0.0], colors="#202020", linewidths=1.0, zorder=3)
    levels = [f * top for f in (0.25, 0.5, 0.75)]
    ax.contour(hh, vv, np.where(disc & (p_bw > 0), p, np.nan), levels=levels,
               colors="white", linewidths=0.5, alpha=0.7, zorder=3)
    handles: list[Any] = [Patch(facecolor=ZERO_STRESS_COLOUR, edgecolor="#666",
                                label="not loaded")]
    if case.cap_centre is not None:
        cap = ((pts @ case.cap_centre) > math.cos(case.cap_radius)) & disc
        if np.any(cap):
            ax.contourf(hh, vv, np.where(disc, cap.astype(float), np.nan), levels=[0.5, 1.5],
                        colors=[CAP_COLOUR], hatches=["///"], zorder=2)
            ax.contour(hh, vv, np.where(disc, cap.astype(float), np.nan), levels=[0.5],
                       colors="#a01c24", linewidths=0.8, zorder=3)
        handles.append(Patch(facecolor=CAP_COLOUR, hatch="///", edgecolor="#a01c24",
                             label="necrotic cap"))
    ax.add_patch(Circle((0, 0), 1.0, facecolor="none", edgecolor="#444", linewidth=0.8,
                        zorder=4))
    # stress pole (ring) and peak (diamond), both open so the colour under them shows;
    # named in the legend rather than on the map, so no label covers the loaded area
    ph, pv, pvis = (float(a) for a in project_to_view(case.pole, view, side=case.side))
    kh, kv, kvis = (float(a) for a in project_to_view(case.peak, view, side=case.side))
    where = {"pole": "peak = pole", "rim": "peak: rim", "cap border": "peak: cap border"}
    handles.append(Line2D([], [], linestyle="none", marker="o", markersize=6,
                          markerfacecolor="none", markeredgecolor="black",
                          label=f"pole, Θ = {_fmt_deg(case.theta_deg)}"))
    handles.append(Line2D([], [], linestyle="none", marker="D", markersize=4.5,
                          markerfacecolor="none", markeredgecolor="black",
                          markeredgewidth=1.2, label=where[case.peak_where]))
    far = []
    if pvis:
        ax.plot([ph], [pv], marker="o", markersize=8, markerfacecolor="none",
                markeredgecolor="black", markeredgewidth=1.3, zorder=5)
    else:
        far.append("stress pole")
    if kvis:
        ax.plot([kh], [kv], marker="D", markersize=5, markerfacecolor="none",
                markeredgecolor="white", markeredgewidth=2.2, zorder=6)
        ax.plot([kh], [kv], marker="D", markersize=5, markerfacecolor="none",
                markeredgecolor="black", markeredgewidth=1.0, zorder=6, gid="peak-marker")
    elif case.peak_where != "pole":
        far.append("peak")
    if far:
        ax.text(-1.25, -1.25, f"{' and '.join(far)} on the far side", fontsize=_TEXT_PT,
                color="#333", ha="left", va="bottom")
    name, lab = _VIEW_LABELS[view]
    if case.mirrored:  # left hip: lateral on the right
        lab = {**lab, "left": lab["right"], "right": lab["left"]}
    kw: dict[str, Any] = {"fontsize": _TEXT_PT, "color": "#333"}
    ax.text(1.06, 0, lab["right"], ha="left", va="center", rotation=90, **kw)
    ax.text(-1.06, 0, lab["left"], ha="right", va="center", rotation=90, **kw)
    ax.text(0, 1.06, lab["top"], ha="center", va="bottom", **kw)
    ax.text(0, -1.06, lab["bottom"], ha="center", va="top", **kw)
    state = "with necrosis" if case.necrotic else "intact"
    fig.text(0.02, 0.965, f"View {name}, {state}", ha="left", va="center", fontsize=8.5)
    peak = (f"$p_\\mathrm{{max}}$ = {case.pmax_bw * factor:.2f} MPa" if case.mpa_per_bw
            else f"$p_\\mathrm{{max}}/W_\\mathrm{{B}}$ = {case.pmax_bw:.0f} m⁻²")
    fig.text(0.02, 0.895, peak, ha="left", va="center", fontsize=_SYMBOL_PT, color="#333")
    if case.note:
        fig.text(0.02, 0.84, case.note, ha="left", va="center", fontsize=_TEXT_PT,
                 color="#9a1b1b", wrap=True)
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.02, 0.02), ncol=2,
              fontsize=_TEXT_PT, frameon=False, handlelength=1.2, columnspacing=0.8,
              handletextpad=0.4, borderaxespad=0.0, labelspacing=0.3)
    fig.text(0.02, 0.015, case.side_note, ha="left", va="bottom", fontsize=_TEXT_PT,
             color="#333")
    cax = fig.add_axes((0.72, 0.20, 0.04, 0.60))
    cb = fig.colorbar(im, cax=cax)
    cb.set_label(f"{qty} [{unit}]", fontsize=_SYMBOL_PT if not case.mpa_per_bw else 8.5,
                 labelpad=2)
    cb.ax.tick_params(labelsize=_TEXT_PT)
    return fig


def stress_map_png(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    view: str = "top",
    with_necrosis: bool = False,
    dpi: int = 150,
    vmax: float | None = None,
    side: str | None = None,
) -> bytes:
    """Static map of the contact stress on the articular sphere, as PNG bytes.

    See :func:`stress_map_figure` for the parameters. :data:`WIDTH_IN` ×
    :data:`HEIGHT_IN` in at ``dpi``.
    """
    with _RENDER_LOCK:
        fig = stress_map_figure(inputs, results, view=view, with_necrosis=with_necrosis,
                                dpi=dpi, vmax=vmax, side=side)
    return figure_bytes(fig, "png")


def stress_map_svg(
    inputs: Mapping[str, Any],
    results: Mapping[str, Any],
    *,
    view: str = "top",
    with_necrosis: bool = False,
    vmax: float | None = None,
    side: str | None = None,
    dpi: int = 200,
) -> str:
    """The stress map of :func:`stress_map_png` as an SVG document string: the map
    itself is an embedded raster at ``dpi``, lines are vectors and every text is real
    text (``svg.fonttype: 'none'``), so a PDF made from it keeps the text as text."""
    with _RENDER_LOCK:
        fig = stress_map_figure(inputs, results, view=view, with_necrosis=with_necrosis,
                                dpi=dpi, vmax=vmax, side=side)
    return figure_bytes(fig, "svg").decode("utf-8")
