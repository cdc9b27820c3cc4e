"""Figures of a batch study: results against ϑCE with the fitted curve (as Daniel 2004,
Figs. 5.20–5.22) and histograms per group, for a paper.

Text stays text in both formats (SVG ``svg.fonttype = "none"``, PDF TrueType fonts), so
a journal's editor can change it; groups differ by colour (Okabe–Ito, safe for colour
blindness) and by marker, so a grey-scale print still tells them apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from app.figures.common import _RENDER_LOCK, FloatArray, figure_bytes

__all__ = ["PALETTE", "VECTOR_POINTS_MAX", "scatter_figure", "histogram_figure",
           "study_figure_bytes", "axis_label"]

#: Okabe & Ito (2008) colours, then markers, one per group in order.
PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000")
_MARKERS = ("o", "s", "^", "D", "v", "P", "X")
#: Quantities drawn in a scaled unit: (factor, unit text).
_SCALE = {"m^-3": (1e-5, "10$^5$ m$^{-3}$")}
_UNIT_TEXT = {"m^-2": "m$^{-2}$", "m^-3": "m$^{-3}$", "deg": "°", "1": "", "": ""}
_SYMBOLS = {"p_max/W_B": "$p_\\mathrm{max}/W_\\mathrm{B}$",
            "G_p/W_B": "$G_p/W_\\mathrm{B}$", "ϑ_F": "$\\vartheta_\\mathrm{F}$",
            "R/W_B": "$R/W_\\mathrm{B}$"}
_CE_LABEL = "centre-edge angle $\\vartheta_\\mathrm{CE}$ [°]"
#: Above this many hips the markers are drawn as one embedded image (text, axes and the
#: curve stay vector): a paper's series are far smaller, and 100,000 vector markers make
#: files of tens of MB that viewers draw slowly.
VECTOR_POINTS_MAX = 5000
_RC: Any = {"svg.fonttype": "none", "pdf.fonttype": 42, "font.size": 10,
       "axes.titlesize": 10, "axes.labelsize": 10, "legend.fontsize": 8}


def axis_label(symbol: str, unit: str) -> str:
    """Axis label ``symbol [unit]`` in mathtext (unit scaled as the data are drawn)."""
    sym = _SYMBOLS.get(symbol, symbol)
    text = _SCALE[unit][1] if unit in _SCALE else _UNIT_TEXT.get(unit, unit)
    return f"{sym} [{text}]" if text else sym


def _scaled(y: FloatArray, unit: str) -> FloatArray:
    return y * _SCALE[unit][0] if unit in _SCALE else y


def _groups(labels: Sequence[str | None], mask: np.ndarray) -> list[tuple[str, np.ndarray]]:
    lab = np.array(["" if x is None else x for x in labels], dtype=object)
    names = list(dict.fromkeys(x for x, m in zip(labels, mask, strict=True)
                               if m and x is not None))
    # a legend entry is a label, not a whole cell (which may hold 32,767 characters)
    out = [(n if len(n) <= 40 else n[:40] + "…", mask & (lab == n)) for n in names]
    rest = mask & (lab == "")
    if rest.any():
        out.append(("no group", rest))
    return out


def _new(figsize: tuple[float, float], dpi: int) -> tuple[Figure, Any]:
    fig = Figure(figsize=figsize, dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    return fig, fig.subplots()


def scatter_figure(ce_deg: Any, y: Any, labels: Sequence[str | None], *, symbol: str,
                   unit: str, curve: tuple[Any, Any, str] | None = None,
                   group_title: str = "group", dpi: int = 100) -> Figure:
    """One result against ϑCE, a marker per hip coloured by group, with the fitted curve.

    Parameters
    ----------
    ce_deg, y : array_like
        Centre-edge angle [deg] and the result [unit] per hip (NaN: left out).
    labels : sequence of str or None
        Group of each hip.
    symbol, unit : str
        Symbol (``"p_max/W_B"`` ...) and unit (``"m^-2"``, ``"m^-3"``, ``"deg"``, ``"1"``).
    curve : (array_like, array_like, str), optional
        The fitted curve: ϑCE [deg], y [unit] and its legend text.
    group_title : str
        Legend title (what the groups are).
    dpi : int
        Resolution of raster output [dots per inch].
    """
    # matplotlib's text layout is not thread-safe: one figure at a time per process
    with _RENDER_LOCK, rc_context(_RC):
        x = np.asarray(ce_deg, dtype=float)
        v = np.asarray(y, dtype=float)
        ok = np.isfinite(x) & np.isfinite(v)
        fig, ax = _new((6.0, 4.2), dpi)
        raster = int(ok.sum()) > VECTOR_POINTS_MAX
        for i, (name, m) in enumerate(_groups(labels, ok)):
            ax.scatter(x[m], _scaled(v[m], unit), s=18, marker=_MARKERS[i % len(_MARKERS)],
                       color=PALETTE[i % len(PALETTE)], alpha=0.8, linewidths=0.4,
                       edgecolors="white", label=f"{name} (n = {int(m.sum())})",
                       rasterized=raster)
        if raster:
            fig.set_dpi(max(dpi, 200))  # the embedded markers at print resolution
        if curve is not None:
            xs, ys, text = curve
            ax.plot(xs, _scaled(np.asarray(ys, dtype=float), unit), color="#333333",
                    linewidth=1.5, label=text)
        if ok.any():  # a steep fitted curve must not squash the data
            lo, hi = np.nanmin(_scaled(v[ok], unit)), np.nanmax(_scaled(v[ok], unit))
            pad = 0.05 * (hi - lo or 1.0)
            ax.set_ylim(lo - pad, hi + pad)
        if unit == "m^-3":
            ax.axhline(0.0, color="#777777", linewidth=0.8, linestyle=":")
        ax.set_xlabel(_CE_LABEL)
        ax.set_ylabel(axis_label(symbol, unit))
        ax.grid(True, alpha=0.3)
        ax.legend(title=group_title, title_fontsize=8, frameon=False)
        fig.tight_layout()
    return fig


def histogram_figure(values: Any, labels: Sequence[str | None], *, symbol: str, unit: str,
                     group_title: str = "group", bins: int = 20, dpi: int = 100) -> Figure:
    """Histogram of one quantity per group (common bins, outlined steps so that the
    groups stay readable where they overlap)."""
    with _RENDER_LOCK, rc_context(_RC):
        v = np.asarray(values, dtype=float)
        ok = np.isfinite(v)
        fig, ax = _new((6.0, 3.6), dpi)
        data = _scaled(v, unit)
        edges = np.histogram_bin_edges(data[ok], bins=bins) if ok.any() else bins
        for i, (name, m) in enumerate(_groups(labels, ok)):
            colour = PALETTE[i % len(PALETTE)]
            ax.hist(data[m], bins=edges, histtype="stepfilled", alpha=0.25, color=colour)
            ax.hist(data[m], bins=edges, histtype="step", linewidth=1.4, color=colour,
                    label=f"{name} (n = {int(m.sum())})")
        ax.set_xlabel(axis_label(symbol, unit))
        ax.set_ylabel("number of hips")
        ax.grid(True, alpha=0.3)
        ax.legend(title=group_title, title_fontsize=8, frameon=False)
        fig.tight_layout()
    return fig


def study_figure_bytes(fig: Figure, fmt: str) -> bytes:
    """``svg`` or ``pdf`` bytes of a study figure, its text kept as text."""
    with rc_context(_RC):
        return figure_bytes(fig, fmt)
