"""Saved pictures of the 3D view: the rendered sphere with what makes it a record.

A PNG saved from the viewer leaves the application, so it carries its own legend (the
colour scale with its unit, the zero-stress and necrosis colours), the record it shows
(patient identifier or analysis id), the date, the side and the state of the head.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from PIL import Image, ImageDraw, ImageFont

from app.viewer.scene import CAP_COLOUR, COLOUR_MAP, ZERO_COLOUR

__all__ = ["annotate_snapshot"]

_FONT_DIRS = (Path("/usr/share/fonts/truetype/dejavu"),)


def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    for d in _FONT_DIRS:
        path = d / "DejaVuSans.ttf"
        if path.exists():
            return ImageFont.truetype(str(path), size)
    return ImageFont.load_default(size)


def annotate_snapshot(picture: Image.Image, lines: Sequence[str], vmin: float, vmax: float,
                      unit: str) -> Image.Image:
    """``picture`` with a band below it: the caption ``lines`` on the left and the colour
    scale ``vmin`` … ``vmax`` [``unit``] with the unloaded and necrotic colours on the
    right.

    Parameters
    ----------
    picture : PIL.Image.Image
        The rendered view (RGB).
    lines : sequence of str
        Caption, one line each (record, date, side, state).
    vmin, vmax : float
        Colour scale of the sphere [unit].
    unit : str
        Unit of the scale, e.g. ``"MPa"`` or ``"m⁻²"`` (p/W_B).

    Returns
    -------
    PIL.Image.Image
        A new RGB image, as wide as ``picture`` (at least 480 px) and taller by the band.
    """
    width = max(picture.width, 480)
    size = max(12, min(20, width // 48))
    font = _font(size)
    line_h = int(size * 1.4)
    # right column, top to bottom: title, colour bar, tick labels, swatches
    band = max(len(lines), 4) * line_h + line_h
    out = Image.new("RGB", (width, picture.height + band), "white")
    out.paste(picture, ((width - picture.width) // 2, 0))
    draw = ImageDraw.Draw(out)
    ink = (20, 20, 20)
    y = picture.height + line_h // 2
    for i, text in enumerate(lines):
        draw.text((size, y + i * line_h), text, fill=ink, font=font)
    bar_w = width // 3
    x0 = width - bar_w - 3 * size
    draw.text((x0, y), f"contact stress p [{unit}]", fill=ink, font=font)
    yb = y + line_h
    ramp = (colormaps[COLOUR_MAP](np.linspace(0.0, 1.0, bar_w))[:, :3] * 255).astype(np.uint8)
    out.paste(Image.fromarray(np.repeat(ramp[None, :, :], size, axis=0)), (x0, yb))
    draw.rectangle((x0, yb, x0 + bar_w, yb + size), outline=(60, 60, 60))
    for frac in (0.0, 0.5, 1.0):
        v = vmin + frac * (vmax - vmin)
        label = (f"{v:.2f}" if unit == "MPa" else f"{v:.0f}").replace("-", "−")
        draw.text((x0 + int(frac * bar_w), yb + size + 2), label, fill=ink, font=font,
                  anchor="ma")
    ys = yb + size + line_h + 4
    for j, (colour, text) in enumerate(((ZERO_COLOUR, "not loaded"),
                                        (CAP_COLOUR, "necrotic cap"))):
        sx = x0 + j * (bar_w // 2)
        draw.rectangle((sx, ys, sx + size, ys + size), fill=tuple(colour[:3]),
                       outline=(60, 60, 60))
        draw.text((sx + size + 4, ys), text, fill=ink, font=font)
    return out
