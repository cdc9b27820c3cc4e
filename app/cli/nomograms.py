"""``hipstress nomograms -o DIR``: the nomograms J.1–J.9 as SVG files and a printable PDF.

Writes ``J1.svg`` … ``J9.svg`` and ``nomograms.pdf`` (docs/nomograms.md). With every one of
``--l-mm --c-mm --h-mm --z-mm --ce-deg --r-mm --weight-n`` the reading path of that hip
is drawn on the charts and the reading (nomogram estimate beside the direct computation,
the JSON of :func:`app.services.nomograms.reading_json`) is printed; ``--x-mm`` is the
hip's own trochanter x for the direct computation (the charts are drawn at 5 mm).
``--rule nearest`` reads by the dissertation's rule (§5.2.3.1: the nearest chart, panel
and curve), ``--rule interpolated`` (default) by linear interpolation between them;
``--errors`` prints the reading error of both rules over the synthetic cohort as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]

_INPUTS = ("l_mm", "c_mm", "h_mm", "z_mm", "ce_deg", "r_mm", "weight_n")


def register(sub: Any) -> None:
    """Add the ``nomograms`` sub-command."""
    p = sub.add_parser("nomograms", help="nomograms J.1-J.9 (SVG and PDF)",
                       description="Write the nomograms J.1-J.9 of docs/nomograms.md as SVG "
                                   "files and one printable PDF.")
    p.add_argument("-o", "--output", required=True, type=Path, metavar="DIR",
                   help="folder to write J1.svg ... J9.svg and nomograms.pdf into")
    for name in _INPUTS + ("x_mm",):
        p.add_argument("--" + name.replace("_", "-"), type=float, default=None)
    p.add_argument("--rule", choices=("interpolated", "nearest"), default="interpolated",
                   help="reading rule: nearest chart, panel and curve (Daniel 2004 "
                        "§5.2.3.1) or linear interpolation between them (default)")
    p.add_argument("--errors", action="store_true",
                   help="print the reading error of both rules over the synthetic cohort "
                        "(JSON)")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from app.figures.nomograms import CHART_IDS, chart_svg, nomograms_pdf
    from app.services.nomograms import error_table, reading_from_values, reading_json
    from hipmodel.validation import InputRangeError

    given = {k: getattr(args, k) for k in _INPUTS if getattr(args, k) is not None}
    reading = None
    if given:
        if len(given) != len(_INPUTS):
            missing = ", ".join("--" + k.replace("_", "-") for k in _INPUTS if k not in given)
            print(f"hipstress nomograms: a reading needs every input; missing {missing}",
                  file=sys.stderr)
            return 2
        try:
            reading = reading_from_values(given, args.x_mm, args.rule)
        except (InputRangeError, ValueError) as exc:
            print(f"hipstress nomograms: {exc}", file=sys.stderr)
            return 2
    out: Path = args.output
    out.mkdir(parents=True, exist_ok=True)
    for chart in CHART_IDS:
        (out / f"{chart}.svg").write_text(chart_svg(chart, reading), encoding="utf-8")
    (out / "nomograms.pdf").write_bytes(nomograms_pdf(reading))
    if reading is not None:
        print(json.dumps(reading_json(reading), indent=2, ensure_ascii=False))
    if args.errors:
        print(json.dumps({"reading_errors": list(error_table())}, indent=2))
    print(f"wrote {len(CHART_IDS)} SVG charts and nomograms.pdf to {out}", file=sys.stderr)
    return 0
