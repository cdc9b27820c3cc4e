"""Figures of an activity (docs/activity.md): the results over the cycle and the stress
map of one instant, normal and dysplastic orientation side by side."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from app.figures.common import COLORMAP, ZERO_STRESS_COLOUR, figure_bytes
from hipmodel.activity import ActivityResult, OrientationSeries

__all__ = ["cycle_svg", "map_svg"]


def cycle_svg(res: ActivityResult, time_label: str = "t") -> str:
    """R/W_B and p_max/W_B of both orientations over the cycle, maxima marked."""
    fig = Figure(figsize=(8.0, 5.4), dpi=100, layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(res.t, res.R_bw, color="C0", gid="curve-R")
    ax1.set_ylabel("R/W$_B$ [1]")
    ax1.grid(alpha=0.3)
    for name, o, c in (("normal", res.normal, "C2"), ("dysplastic", res.dysplastic, "C3")):
        ax2.plot(res.t, o.p_max, color=c, label=name, gid=f"curve-{name}")
        if np.isfinite(o.p_max).any():
            i = int(np.nanargmax(o.p_max))
            ax2.plot([res.t[i]], [o.p_max[i]], "v", color=c, gid=f"max-{name}")
            ax2.annotate(f"max {o.p_max[i]:.0f}", (res.t[i], o.p_max[i]), xytext=(4, 4),
                         textcoords="offset points", fontsize=8, color=c)
        bad = ~o.valid
        if bad.any():
            ax2.plot(res.t[bad], np.zeros(int(bad.sum())), "x", color=c,
                     gid=f"invalid-{name}")
    if np.isfinite(res.R_bw).any():
        i = int(np.nanargmax(res.R_bw))
        ax1.plot([res.t[i]], [res.R_bw[i]], "v", color="C0", gid="max-R")
    ax2.set_ylabel("p$_{max}$/W$_B$ [m$^{-2}$]")
    ax2.set_xlabel(f"{time_label} [s or % cycle]")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3)
    return figure_bytes(fig, "svg").decode("utf-8")


def _map(ax, o: OrientationSeries, i: int, title: str, vmax: float) -> None:
    th = np.radians(np.linspace(0, 90, 46))
    ph = np.radians(np.linspace(0, 360, 121))
    T, P = np.meshgrid(th, ph, indexing="ij")
    u = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1)
    ax.set_title(title, fontsize=10)
    ax.set_yticks([30, 60, 90])
    ax.set_ylim(0, 90)
    if not o.valid[i]:
        ax.pcolormesh(P, np.degrees(T), np.zeros_like(T), cmap="Greys", vmin=0, vmax=1)
        ax.text(0, 0, f"not valid:\n{o.reason[i]}", ha="center", va="center", fontsize=8)
        return
    ta, pa = o.pole_theta[i], o.phi_ra[i]
    pole = np.array([np.sin(ta) * np.cos(pa), np.sin(ta) * np.sin(pa), np.cos(ta)])
    p = o.p0[i] * np.maximum(0.0, u @ pole)
    mesh = ax.pcolormesh(P, np.degrees(T), np.where(p > 0, p, np.nan), cmap=COLORMAP,
                         vmin=0, vmax=vmax, shading="auto")
    ax.set_facecolor(ZERO_STRESS_COLOUR)
    if ta <= np.pi / 2:
        ax.plot([pa], [np.degrees(ta)], "r+", markersize=10)
    ax.figure.colorbar(mesh, ax=ax, shrink=0.7, label="p/W$_B$ [m$^{-2}$]")


def map_svg(res: ActivityResult, i: int) -> str:
    """Stress on the acetabular hemisphere at sample i (polar: angle from the axis,
    azimuth about it), normal and dysplastic on one colour scale."""
    fig = Figure(figsize=(9.0, 4.0), dpi=100, layout="constrained")
    a1 = fig.add_subplot(1, 2, 1, projection="polar")
    a2 = fig.add_subplot(1, 2, 2, projection="polar")
    vals = [v for v in (res.normal.p_max[i], res.dysplastic.p_max[i]) if np.isfinite(v)]
    vmax = max(vals) if vals else 1.0
    _map(a1, res.normal, i, "normal orientation", vmax)
    _map(a2, res.dysplastic, i, "dysplastic orientation", vmax)
    fig.suptitle(f"Stress at sample {i} (t = {res.t[i]:g}); radius: angle from the "
                 "acetabular axis [°]", fontsize=10)
    return figure_bytes(fig, "svg").decode("utf-8")
