"""Generate the figures of the model documentation into ``docs/figures/``.

Every figure comes from :mod:`app.figures`, the plotting module the result page and the
PDF report use, so the documentation shows exactly what the product draws.

Run from the repository root::

    .venv/bin/python docs/make_figures.py            # writes docs/figures/
    .venv/bin/python docs/make_figures.py --out DIR  # somewhere else

Figures
-------
``ce_sweep.{png,svg}``
    p_max/W_B and the pole angle Θ against ϑCE (−10…60°) for the reference pelvis
    (R/W_B 2.348, ϑR 9.13°, r 25 mm, docs/models.md §2) and for hip A (§9).
``gradient_sweep.{png,svg}``
    G_p/W_B against ϑCE, changing sign where the stress pole crosses the lateral rim.
``hip_a_section.svg``, ``hip_a_section_necrosis.svg``
    Frontal-plane section of hip A, intact and with the necrosis of §9
    (ϑN 4°, φN 180°, ϑ0 28°).
``hip_a_top.png``, ``hip_a_top_necrosis.png``, ``hip_a_frontal.png``,
``hip_a_frontal_necrosis.png``
    Stress maps of hip A (70 kg, MPa) seen from above and from the front.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(ROOT))

from app import figures  # noqa: E402
from app.schemas.inputs import HipInputs  # noqa: E402
from app.services.compute import compute  # noqa: E402

#: Hip A of Daniel 2004, Tab. 5.5 (docs/models.md §9), with a body mass of 70 kg.
HIP_A: dict[str, Any] = {
    "l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4,
    "r_mm": 22.5, "ce_deg": 32.0, "weight_kg": 70.0,
    "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0},
}
MAX_BYTES = 300_000  # each committed figure stays below this


def _render(make: Callable[[list[dict[str, Any]]], Figure], cases: list[dict[str, Any]],
            fmt: str) -> bytes:
    return figures.figure_bytes(make(cases), fmt)


def build(out: Path) -> list[tuple[Path, int, float]]:
    """Write every documentation figure into ``out``; return (path, bytes, seconds)."""
    out.mkdir(parents=True, exist_ok=True)
    inputs = HipInputs(**HIP_A).model_dump()
    results = compute(HipInputs(**inputs))
    force = results["force"]
    cases: list[dict[str, Any]] = [
        {"label": "reference pelvis (R/W_B 2.348, ϑR 9.13°, r 25 mm)",
         "force_bw": 2.348, "theta_r_deg": 9.13, "r_mm": 25.0},
        {"label": f"hip A (R/W_B {force['R_bw']:.2f}, ϑR {force['theta_R_deg']:.2f}°, "
                  f"r {inputs['r_mm']:g} mm)",
         "force_bw": force["R_bw"], "theta_r_deg": force["theta_R_deg"],
         "r_mm": inputs["r_mm"]},
    ]
    written: list[tuple[Path, int, float]] = []

    def save(name: str, make: Callable[[], bytes | str]) -> None:
        t0 = time.perf_counter()
        data = make()
        seconds = time.perf_counter() - t0
        raw = data.encode("utf-8") if isinstance(data, str) else data
        path = out / name
        path.write_bytes(raw)
        if len(raw) >= MAX_BYTES:
            raise SystemExit(f"{path} is {len(raw)} bytes, over the {MAX_BYTES} limit")
        written.append((path, len(raw), seconds))

    for fmt in ("png", "svg"):
        save(f"ce_sweep.{fmt}",
             partial(_render, figures.ce_sweep_figure, cases, fmt))
        save(f"gradient_sweep.{fmt}",
             partial(_render, figures.gradient_sweep_figure, cases, fmt))
    for nec, suffix in ((False, ""), (True, "_necrosis")):
        save(f"hip_a_section{suffix}.svg",
             partial(figures.frontal_section_svg, inputs, results, with_necrosis=nec))
        for view in ("top", "frontal"):
            save(f"hip_a_{view}{suffix}.png",
                 partial(figures.stress_map_png, inputs, results, view=view,
                         with_necrosis=nec, dpi=110))
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures",
                        help="output directory (default docs/figures)")
    args = parser.parse_args(argv)
    for path, size, seconds in build(args.out):
        print(f"{path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}  "
              f"{size / 1024:6.1f} kB  {seconds * 1000:6.0f} ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
