"""The nomograms J.1–J.9 as figures (docs/nomograms.md), optionally with a reading path.

Each chart is a matplotlib figure built without pyplot; curves carry SVG ids
(``curve-z40`` = z 40 mm, ``curve-R3.0`` = R/W_B 3.0) and the reading path the id
``reading-path``, so that the SVGs can be checked and styled. :func:`nomograms_pdf`
puts all nine on A4 pages (text stays text: ``svg.fonttype`` / PDF Type 42).
"""

from __future__ import annotations

import io
from collections.abc import Iterable
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_pdf import PdfPages
from matplotlib.figure import Figure

from app.figures.common import _RENDER_LOCK, figure_bytes
from hipmodel.nomograms import (
    CHART_X,
    HALF_L,
    J1_Z,
    J2_C,
    J2_H,
    J2_Z,
    J7_R_BW,
    J7_RANGES_DEG,
    Reading,
    j1_values,
    j2_values,
    j7_values,
)

__all__ = ["CHART_IDS", "chart_figure", "chart_svg", "nomograms_pdf"]

#: The nine charts, in order.
CHART_IDS = ("J1", "J2", "J3", "J4", "J5", "J6", "J7", "J8", "J9")
_PATH_COLOUR = "#d73027"
_CM = 100.0


def _curve_style(i: int) -> dict[str, Any]:
    return {"color": f"C{i % 10}", "linewidth": 1.4}


def _path(ax: Axes, xs: Iterable[float], ys: Iterable[float], label: str) -> None:
    """Draw a reading: dashed lines from the axes to the point read off, and the point."""
    xv, yv = list(xs), list(ys)
    # limits from the curves first (autoscaling is lazy), then frozen for the path
    x0, y0 = ax.get_xlim()[0], ax.get_ylim()[0]
    ax.autoscale(False)
    line, = ax.plot([xv[0], xv[0], x0], [y0, yv[0], yv[0]], "--", color=_PATH_COLOUR,
                    linewidth=1.2)
    line.set_gid("reading-path")
    pt, = ax.plot(xv, yv, "o", color=_PATH_COLOUR, markersize=6)
    pt.set_gid("reading-point")
    ax.annotate(label, (xv[0], yv[0]), xytext=(6, 6), textcoords="offset points",
                color=_PATH_COLOUR, fontsize=9)


def _j1(fig: Figure, reading: Reading | None, x: float) -> None:
    ax = fig.add_subplot()
    for i, z in enumerate(J1_Z):
        line, = ax.plot(HALF_L * _CM, j1_values(HALF_L, z, x), **_curve_style(i),
                        label=f"z = {z * _CM:g} cm")
        line.set_gid(f"curve-z{z * 1000:.0f}")
    ax.set_xlabel("l/2 [cm]")
    ax.set_ylabel("R/W$_B$ [1]")
    ax.set_title("J.1  Hip joint resultant force (C, H of the reference pelvis)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    if reading is not None:
        _path(ax, [reading.inputs["l"] / 2 * _CM], [reading.R_bw],
              f"R/W$_B$ ≈ {reading.R_bw:.2f}")


def _j2(fig: Figure, k: int, reading: Reading | None, x: float) -> None:
    C = J2_C[k]
    axes = fig.subplots(1, len(J2_H), sharey=True)
    for ax, H in zip(axes, J2_H, strict=True):
        for i, z in enumerate(J2_Z):
            line, = ax.plot(HALF_L * _CM, np.degrees(j2_values(HALF_L, C, H, z, x)),
                            **_curve_style(i), label=f"z = {z * _CM:g} cm")
            line.set_gid(f"curve-H{H * 1000:.0f}-z{z * 1000:.0f}")
        ax.set_title(f"H = {H * _CM:g} cm", fontsize=10)
        ax.set_xlabel("l/2 [cm]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("ϑ$_R$ [°]")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"J.{k + 2}  Inclination of the resultant force, C = {C * _CM:g} cm")
    if reading is not None and reading.chart_c == k:
        ax = axes[int(np.argmin(np.abs(np.asarray(J2_H) - reading.inputs["H"])))]
        _path(ax, [reading.inputs["l"] / 2 * _CM], [np.degrees(reading.theta_R)],
              f"ϑ$_R$ ≈ {np.degrees(reading.theta_R):.1f}°")


def _j7(fig: Figure, k: int, reading: Reading | None) -> None:
    lo, hi = J7_RANGES_DEG[k]
    a = np.linspace(lo, hi, 101)
    ax = fig.add_subplot()
    for i, R in enumerate(J7_R_BW):
        line, = ax.plot(a, j7_values(np.radians(a), R), **_curve_style(i),
                        label=f"R/W$_B$ = {R:g}")
        line.set_gid(f"curve-R{R:.1f}")
    ax.set_xlabel("ϑ$_R$ + ϑ$_{CE}$ [°]")
    ax.set_ylabel("p$_{max}$ r²/W$_B$ [1]")
    ax.set_title(f"J.{k + 7}  Peak contact stress, ϑ$_R$ + ϑ$_{{CE}}$ {lo:g}–{hi:g}°")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3)
    if reading is not None:
        s = np.degrees(reading.theta_R + reading.inputs["theta_ce"])
        if lo <= s <= hi or (k == 0 and s < lo) or (k == 2 and s > hi):
                _path(ax, [s], [reading.pr2_bw], f"p$_{{max}}$r²/W$_B$ ≈ {reading.pr2_bw:.3f}")


def chart_figure(chart: str, reading: Reading | None = None, *, x: float = CHART_X,
                 size: tuple[float, float] | None = None) -> Figure:
    """The figure of one chart (``"J1"`` … ``"J9"``), with the reading path if given.

    Parameters
    ----------
    chart : str
        One of :data:`CHART_IDS`.
    reading : Reading, optional
        Drawn on J.1, on the J.2–J.6 chart nearest to C (panel nearest to H) and on
        the J.7–J.9 chart containing ϑR + ϑCE.
    x : float, optional
        Vertical trochanter coordinate of the curves [m].
    """
    if chart not in CHART_IDS:
        raise ValueError(f"unknown chart {chart!r}")
    n = int(chart[1])
    wide = 2 <= n <= 6
    fig = Figure(figsize=size or ((11.0, 4.2) if wide else (7.0, 4.8)), dpi=100,
                 layout="constrained")
    if n == 1:
        _j1(fig, reading, x)
    elif wide:
        _j2(fig, n - 2, reading, x)
    else:
        _j7(fig, n - 7, reading)
    fig.text(0.995, 0.005, f"curves at x = {x * 1000:g} mm (docs/nomograms.md)",
             ha="right", va="bottom", fontsize=7, color="#555555")
    return fig


def chart_svg(chart: str, reading: Reading | None = None, *, x: float = CHART_X) -> str:
    """The SVG text of one chart."""
    return figure_bytes(chart_figure(chart, reading, x=x), "svg").decode("utf-8")


def nomograms_pdf(reading: Reading | None = None, *, x: float = CHART_X) -> bytes:
    """All nine charts as a printable PDF, one per A4 landscape page."""
    buf = io.BytesIO()
    with _RENDER_LOCK, rc_context({"pdf.fonttype": 42}):
        with PdfPages(buf, metadata={"Title": "HIPSTRESS nomograms J.1-J.9",
                                     "CreationDate": None}) as pdf:
            for chart in CHART_IDS:
                pdf.savefig(chart_figure(chart, reading, x=x, size=(11.69, 8.27)))
    return buf.getvalue()
