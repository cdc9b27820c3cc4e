"""Colours of the 3D stress scene: the colour map, vertex colours and the legend.

Loaded vertices take a perceptually uniform colour map (viridis, :data:`COLOUR_MAP`),
unloaded ones (outside the acetabular hemisphere or the cosine lobe) a neutral grey
(:data:`ZERO_COLOUR`), and the necrotic cap, when the "with necrosis" state is shown, a
red that the colour map never produces (:data:`CAP_COLOUR`). glTF vertex colours are
linear, hence :func:`srgb_to_linear`. The legend (colour bar with units and the
zero-stress and necrosis swatches) is the HTML of :attr:`StressScene.legend_html
<app.viewer.scene.StressScene.legend_html>`.

Split out of :mod:`app.viewer.scene`, which re-exports the public names.
"""

from __future__ import annotations

import html
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from app.viewer.scene import State

__all__ = [
    "CAP_COLOUR",
    "COLOUR_MAP",
    "ZERO_COLOUR",
    "colour_lut",
    "colour_values",
    "srgb_to_linear",
]

#: Name of the matplotlib colour map used for the stress (perceptually uniform).
COLOUR_MAP = "viridis"
#: RGBA of vertices that carry no stress (grey: not part of the colour map).
ZERO_COLOUR = (165, 165, 165, 255)
#: RGBA of the necrotic (non-weight-bearing) cap in the "with necrosis" state.
CAP_COLOUR = (215, 48, 39, 255)


@lru_cache(maxsize=4)
def colour_lut(name: str = COLOUR_MAP, n: int = 256) -> NDArray[np.uint8]:
    """RGBA lookup table (n, 4) of a matplotlib colour map, lowest value first."""
    import matplotlib

    lut = matplotlib.colormaps[name](np.linspace(0.0, 1.0, n))
    out = np.asarray(np.rint(lut * 255), dtype=np.uint8)
    out.flags.writeable = False
    return out


def _srgb_table() -> NDArray[np.uint8]:
    c = np.arange(256) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.asarray(np.rint(lin * 255), dtype=np.uint8)


_SRGB_TO_LINEAR = _srgb_table()


def srgb_to_linear(rgba: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """sRGB-encoded RGBA uint8 to linear-light RGBA uint8 (alpha unchanged)."""
    rgba = np.asarray(rgba, dtype=np.uint8)
    out = _SRGB_TO_LINEAR[rgba]
    out[..., 3] = rgba[..., 3]
    return out


def colour_values(
    values: NDArray[np.float64], vmin: float, vmax: float, *, lut: NDArray[np.uint8] | None = None
) -> NDArray[np.uint8]:
    """RGBA colours (n, 4) of stress values on the scale ``[vmin, vmax]``.

    Values ≤ 0 (no contact) get :data:`ZERO_COLOUR`; loaded values are clipped to the
    scale, so ``vmax`` and above take the top colour of the map.
    """
    lut = colour_lut() if lut is None else lut
    span = vmax - vmin if vmax > vmin else 1.0
    t = np.clip((values - vmin) / span, 0.0, 1.0)
    idx = np.rint(t * (len(lut) - 1)).astype(np.intp)
    colours = lut[idx].copy()
    colours[values <= 0.0] = ZERO_COLOUR
    return colours


def _fmt(value: float, unit: str) -> str:
    return f"{value:.2f} MPa" if unit == "MPa" else f"{value:.0f} m⁻²"


def _legend_html(
    scale: tuple[float, float], unit: str, state: State, necrosis: bool, auto: bool,
    side: str | None = None,
) -> str:
    lut = colour_lut()
    stops = ", ".join(
        f"rgb({r},{g},{b}) {100 * i / 10:.0f}%"
        for i, (r, g, b, _) in enumerate(lut[np.linspace(0, 255, 11).astype(int)])
    )
    lo, hi = scale
    quantity = "p" if unit == "MPa" else "p/W<sub>B</sub>"
    ticks = "".join(
        f"<span>{html.escape(_fmt(lo + f * (hi - lo), unit).split()[0])}</span>"
        for f in (0.0, 0.5, 1.0)
    )
    swatch = (
        '<span style="display:inline-block;width:0.9em;height:0.9em;'
        'vertical-align:middle;border:1px solid #666;background:rgb({},{},{})"></span>'
    )
    items = [f"{swatch.format(*ZERO_COLOUR[:3])} no contact stress"]
    if necrosis and state == "necrosis":
        items.append(f"{swatch.format(*CAP_COLOUR[:3])} necrotic cap (unloaded)")
    elif necrosis:
        items.append("dark red circle: border of the necrotic cap (loaded in this view)")
    items.append("black circle: acetabular rim")
    items.append("red ball: stress pole; white ball: peak p<sub>max</sub> (where not at the "
                 "pole)")
    items.append("right-hip convention (side not recorded)" if side is None
                 else f"{side} hip" + (" (mirrored from the model's right-hip convention)"
                                       if side == "left" else ""))
    mode = "automatic (0 … p<sub>max</sub>)" if auto else "fixed"
    return (
        '<div style="font:13px/1.35 system-ui,sans-serif;padding:2px 0">'
        f"<div><b>Contact stress {quantity} [{html.escape(unit)}]</b></div>"
        f'<div style="height:14px;border:1px solid #666;'
        f'background:linear-gradient(to right, {stops})"></div>'
        f'<div style="display:flex;justify-content:space-between">{ticks}</div>'
        f"<div>scale: {mode}</div>"
        f'<div>{"<br>".join(items)}</div>'
        "</div>"
    )
