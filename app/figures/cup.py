"""Figures of the physiognomic cup (docs/cup.md): stress maps of the intact cup and of
the cup with its hole side by side, and p_max over an activity for both."""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from app.figures.common import COLORMAP, ZERO_STRESS_COLOUR, figure_bytes
from hipmodel.cup import CupResult, CupSeries

__all__ = ["maps_svg", "cycle_svg"]


def _hole_outline(res: CupResult, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Border of the hole as (azimuth from the medial meridian [rad], polar angle [deg])."""
    c = res.hole_centre
    helper = np.array([0.0, 0.0, 1.0]) if abs(c[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
    t1 = np.cross(c, helper)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(c, t1)
    s = np.linspace(0, 2 * np.pi, 181)
    b = np.cos(size) * c + np.sin(size) * (np.cos(s)[:, None] * t1 + np.sin(s)[:, None] * t2)
    theta = np.degrees(np.arctan2(np.hypot(b[:, 0], b[:, 1]), b[:, 2]))
    phi = np.unwrap(np.arctan2(b[:, 1], b[:, 0]) - res.medial_azimuth)
    return phi, theta


def _map(ax, res: CupResult, s: CupSeries, i: int, title: str, vmax: float, size: float,
         with_hole: bool, gid: str) -> None:
    th = np.radians(np.linspace(0, 90, 91))
    ph = np.radians(np.linspace(0, 360, 181))
    T, P = np.meshgrid(th, ph, indexing="ij")
    # azimuth of the drawing = azimuth from the medial meridian
    A = P + res.medial_azimuth
    u = np.stack([np.sin(T) * np.cos(A), np.sin(T) * np.sin(A), np.cos(T)], -1)
    ax.set_title(title, fontsize=10)
    ax.set_yticks([30, 60, 90])
    ax.set_ylim(0, 90)
    ax.set_xticks(np.radians([0, 90, 180, 270]), ["medial", "90°", "180°", "270°"],
                  fontsize=8)
    ophi, otheta = _hole_outline(res, size)
    if not s.valid[i]:
        ax.pcolormesh(P, np.degrees(T), np.zeros_like(T), cmap="Greys", vmin=0, vmax=1,
                      shading="auto", rasterized=True)
        ax.text(0, 0, f"outside the model's validity:\n{s.reason[i].replace('_', ' ')}",
                ha="center", va="center", fontsize=8, gid=f"{gid}-invalid")
        ax.plot(ophi, otheta, "k--", linewidth=1, gid=f"{gid}-hole")
        return
    ta, pa = s.theta_a[i], s.phi_a[i] + res.medial_azimuth
    pole = np.array([np.sin(ta) * np.cos(pa), np.sin(ta) * np.sin(pa), np.cos(ta)])
    p = s.p0[i] * np.maximum(0.0, u @ pole)
    if with_hole:
        p = np.where(u @ res.hole_centre > np.cos(size), 0.0, p)
    mesh = ax.pcolormesh(P, np.degrees(T), np.where(p > 0, p, np.nan), cmap=COLORMAP,
                         vmin=0, vmax=vmax, shading="auto", gid=f"{gid}-stress",
                         rasterized=True)  # an image: 33k cells as paths are 6 MB of SVG
    ax.set_facecolor(ZERO_STRESS_COLOUR)
    ax.plot(ophi, otheta, "k-" if with_hole else "k:", linewidth=1.2, gid=f"{gid}-hole")
    if ta <= np.pi / 2:
        ax.plot([s.phi_a[i]], [np.degrees(ta)], "r+", markersize=10, gid=f"{gid}-pole")
    ax.figure.colorbar(mesh, ax=ax, shrink=0.7, label="p/W$_B$ [m$^{-2}$]")


def maps_svg(res: CupResult, i: int, hole_size: float) -> str:
    """Stress on the cup at sample i, intact and with the hole, on one colour scale
    (polar: angle from the cup's pole, azimuth from the medial meridian). ``hole_size``
    is ϑ0 [rad]; the hole is outlined on both maps (dotted on the intact one)."""
    fig = Figure(figsize=(9.0, 4.2), dpi=100, layout="constrained")
    a1 = fig.add_subplot(1, 2, 1, projection="polar")
    a2 = fig.add_subplot(1, 2, 2, projection="polar")
    vals = [v for v in (res.intact.p_max[i], res.hole.p_max[i]) if np.isfinite(v)]
    vmax = max(vals) if vals else 1.0
    _map(a1, res, res.intact, i, "intact cup", vmax, hole_size, False, "intact")
    _map(a2, res, res.hole, i, "cup with the hole", vmax, hole_size, True, "hole")
    fig.suptitle("Contact stress on the cup; radius: angle from the cup's pole [°], "
                 "azimuth from the medial meridian; + stress pole", fontsize=10)
    return figure_bytes(fig, "svg").decode("utf-8")


def cycle_svg(res: CupResult, t: np.ndarray, time_label: str = "t") -> str:
    """p_max/W_B over an activity, intact and with the hole; × samples refused."""
    fig = Figure(figsize=(8.0, 3.6), dpi=100, layout="constrained")
    ax = fig.subplots()
    for name, s, c in (("intact", res.intact, "C0"), ("with the hole", res.hole, "C3")):
        gid = "intact" if s is res.intact else "hole"
        ax.plot(t, s.p_max, color=c, label=name, gid=f"curve-{gid}")
        bad = ~s.valid
        if bad.any():
            ax.plot(t[bad], np.zeros(int(bad.sum())), "x", color=c, gid=f"invalid-{gid}")
    ax.set_ylabel("p$_{max}$/W$_B$ [m$^{-2}$]")
    ax.set_xlabel(f"{time_label} [s or % cycle]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return figure_bytes(fig, "svg").decode("utf-8")
