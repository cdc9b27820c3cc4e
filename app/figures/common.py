"""Shared pieces of the figures: colours, the case data read from a stored record, the
stress field evaluated exactly as the 3D viewer does, and rendering to bytes."""

from __future__ import annotations

import base64
import io
import math
import threading
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from matplotlib import rc_context
from matplotlib.figure import Figure
from numpy.typing import NDArray

from hipmodel.geometry import acetabular_frame, anatomical_to_model, unit_from_angles
from hipmodel.peak import peak_location
from hipmodel.stress import stress_field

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
#: Sides of a hip as the patient record has them; None = not recorded.
SIDES = ("left", "right")
#: Smallest text of any figure at the size the report lays it out [pt] (print legibility).
MIN_TEXT_PT = 7.0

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
    peak: FloatArray  # unit vector to the point of p_max, model frame
    peak_where: str  # "pole", "rim" or "cap border" (hipmodel.peak)
    side: str | None  # "left", "right" or None (not recorded: right-hip convention)

    @property
    def mirrored(self) -> bool:
        """A left hip: drawn mirrored left–right, so that it looks like the radiograph."""
        return self.side == "left"

    @property
    def side_note(self) -> str:
        """What the drawing shows, said on every figure."""
        if self.side is None:
            return "right-hip convention (side not recorded)"
        return f"{self.side} hip, seen from the front"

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
    side: str | None = None,
) -> _Case:
    if side is not None and side not in SIDES:
        raise ValueError(f"side must be 'left', 'right' or None, {side!r} was given")
    force = results["force"]
    stress = results["stress"]
    if stress.get("valid", True) is False:  # nothing to draw: say so, never a made-up map
        raise ValueError("no contact stress to draw: "
                         + str(stress.get("message") or stress.get("reason")))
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
    ce = math.radians(float(inputs["ce_deg"]))
    peak = peak_location(
        block["pole_vector"], acetabular_frame(ce)[2],
        cap_centre=cap_centre if necrotic else None,
        cap_radius=cap_radius if necrotic else 0.0,
        pole_in_weight_bearing_area=block.get("pole_in_weight_bearing_area"),
        pole_in_cap=block.get("pole_in_cap") if necrotic else False,
    )
    if scale_bw is None:
        scale_bw = float(stress["pmax_bw"])
        if nec is not None:
            # intact and necrotic drawings of one record share the scale (side by side)
            scale_bw = max(scale_bw, float(nec["pmax_bw"]))
    return _Case(
        ce=ce,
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
        peak=np.asarray(peak.point, dtype=float),
        peak_where=peak.where,
        side=side,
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


def _minus(s: str) -> str:
    """Hyphen-minus of formatted numbers → the true minus sign U+2212."""
    return s.replace("-", "−")


def _fmt_deg(v: float) -> str:
    return _minus(f"{v:.1f}°")


def _fmt_num(v: float, digits: int) -> str:
    return _minus(f"{v:.{digits}f}")


def figure_bytes(fig: Figure, fmt: str = "png") -> bytes:
    """Render a figure to ``png`` or ``svg`` bytes (Agg / SVG backend, no pyplot)."""
    buf = io.BytesIO()
    # fixed hash salt and no date: the same record gives byte-identical files; SVG text
    # stays text (not glyph paths), so it can be read, searched and measured in a PDF
    with _RENDER_LOCK, rc_context({"svg.hashsalt": "hipstress", "svg.fonttype": "none"}):
        # PNG at zlib level 1: a third of the encoding time; the pictures go into data
        # URIs and PDFs (which WeasyPrint re-compresses), so the larger file costs little.
        extra: dict[str, Any] = {"pil_kwargs": {"compress_level": 1}} if fmt == "png" else {}
        fig.savefig(buf, format=fmt, dpi=fig.dpi, facecolor="white",
                    metadata={"Software": None} if fmt == "png" else {"Date": None}, **extra)
    return buf.getvalue()


def svg_data_uri(svg: str) -> str:
    """``data:image/svg+xml;base64,...`` URI of an SVG document: an ``<img>`` keeps its
    ids apart from the page's (matplotlib's ids would clash between two maps inline)."""
    return "data:image/svg+xml;base64," + base64.b64encode(svg.encode("utf-8")).decode("ascii")


def png_data_uri(png: bytes) -> str:
    """``data:image/png;base64,...`` URI for embedding a PNG in HTML or a PDF."""
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")

