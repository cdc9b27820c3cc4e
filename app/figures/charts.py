"""Charts: parameter sweeps of the frontal-plane model and the static-optimisation chart."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.figures.common import (
    _RENDER_LOCK,
    COLORMAP,
    ZERO_STRESS_COLOUR,
    FloatArray,
    figure_bytes,
)
from hipmodel.indices import RULES
from hipmodel.stress import contact_stress_frontal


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
    peak, ce_dys = RULES["peak_stress_normalised"].threshold, RULES["centre_edge_angle"]
    ax1.axhline(peak, color="#b2182b", linestyle=":", linewidth=1)
    ax1.text(ce[-1], peak, f"{RULES['peak_stress'].threshold:g} MPa at 70 kg",
             color="#b2182b", ha="right", va="bottom", fontsize=8)
    for a in (ax1, ax2):
        a.axvspan(ce[0], ce_dys.threshold, color="#f4d6d6", alpha=0.5, zorder=0, lw=0)
    ax1.text(0.01, 0.04, f"dysplastic (ϑCE < {ce_dys.threshold:g}°)", transform=ax1.transAxes,
             fontsize=8, color="#8c1020")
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

_POWER = re.compile(r"\^(\d+)$")
_CRITERION_TEX = {
    "F/Fmax": r"F/F_\mathrm{max}",
    "F/Mmax": r"F/M_\mathrm{max}",
    "My(F/Mmax)": r"M_y(F/M_\mathrm{max})",
    "Rlin": r"R_\mathrm{lin}",
    "Rnonlin": r"R_\mathrm{nonlin}",
}


def criterion_label(label: str) -> str:
    """A criterion's published label typeset for a chart (matplotlib mathtext).

    ``"sigma^2"`` → σ², ``"(F/Fmax)^2"`` → (F/F_max)², ``"Rlin"`` → R_lin; names such
    as ``"GTO-lin"`` or ``"double-LP"`` stay as they are (their hyphen is not a minus).
    The criterion ids and labels in data and JSON are unchanged.
    """
    power = _POWER.search(label)
    base = label[: power.start()] if power else label
    bracketed = base.startswith("(") and base.endswith(")")
    core = base[1:-1] if bracketed else base
    if core == "sigma":
        tex = r"\sigma"
    elif core == "F":
        tex = "F"
    elif core in _CRITERION_TEX:
        tex = _CRITERION_TEX[core]
    else:
        return label
    if bracketed:
        tex = f"({tex})"
    if power:
        tex += f"^{{{power.group(1)}}}"
    return f"${tex}$"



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
        Criterion names, one per row, as published (``"sigma^2"``); typeset by
        :func:`criterion_label` for the axis.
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
    ax_r.set_yticks(y, [criterion_label(str(lab)) for lab in labels], fontsize=8)
    ax_r.invert_yaxis()
    ax_r.set_xlim(0, xmax)
    ax_r.set_xlabel("$|R|/W_\\mathrm{B}$ [1]", fontsize=9)
    ax_r.grid(True, axis="x", alpha=0.3)
    ax_r.tick_params(axis="x", labelsize=8)
    cmap = colormaps[COLORMAP].with_extremes(bad=ZERO_STRESS_COLOUR)
    im = ax_a.imshow(np.ma.masked_invalid(act), aspect="auto", cmap=cmap, vmin=0.0, vmax=1.0,
                     interpolation="nearest")
    ax_a.set_xticks(np.arange(m), list(muscle_names), rotation=90, fontsize=7)
    ax_a.set_xlabel("muscle", fontsize=9)
    ax_a.tick_params(axis="y", labelleft=False)
    cb = fig.colorbar(im, cax=cax)
    cb.set_label("activation $\\sigma/\\sigma_\\mathrm{max}$ [1]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def optimisation_svg(*args: Any, **kwargs: Any) -> str:
    """:func:`optimisation_figure` as an SVG document string."""
    with _RENDER_LOCK:
        fig = optimisation_figure(*args, **kwargs)
    return figure_bytes(fig, "svg").decode("utf-8")
