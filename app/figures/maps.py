"""Stress maps: the contact stress on the articular sphere seen from above or the front
(matplotlib, orthographic back-projection of every pixel)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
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


