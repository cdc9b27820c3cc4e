"""``hipstress activity IN.csv [--json]``: contact stress over an activity (docs/activity.md).

IN.csv holds a measured hip force over a cycle (format in docs/activity.md; the OrthoLoad
column layout is read as it is). Per sample: R/W_B, ϑ_Ra, the pole Θ_a and p_max/W_B for
a normal (β 49.4°) and a dysplastic (β 10°) orientation, γ 70.3°, r 27 mm, all adjustable.
``--json`` prints :func:`app.services.activity.result_json`. An unreadable file exits 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``activity`` sub-command."""
    p = sub.add_parser("activity", help="contact stress over an activity (measured force)",
                       description="Contact stress over a measured hip force series, normal "
                                   "and dysplastic acetabular orientation side by side.")
    p.add_argument("input", type=Path, metavar="IN.csv")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--beta-normal", type=float, default=49.4, metavar="DEG")
    p.add_argument("--beta-dysplastic", type=float, default=10.0, metavar="DEG")
    p.add_argument("--gamma", type=float, default=70.3, metavar="DEG")
    p.add_argument("--r-mm", type=float, default=27.0, metavar="MM")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from app.services.activity import ActivityFormatError, parse_csv, result_json
    from hipmodel.activity import activity_stress

    try:
        if not 15.0 <= args.r_mm <= 40.0:
            raise ActivityFormatError("r must lie in 15-40 mm")
        t, F, tcol = parse_csv(args.input.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ActivityFormatError) as exc:
        print(f"hipstress activity: {exc}", file=sys.stderr)
        if args.json:
            print(json.dumps({"error": {"kind": "invalid_input", "message": str(exc)}}))
        return 2
    res = activity_stress(t, F, beta_normal=math.radians(args.beta_normal),
                          beta_dysplastic=math.radians(args.beta_dysplastic),
                          gamma=math.radians(args.gamma), r=args.r_mm / 1000)
    out = result_json(res, beta_normal_deg=args.beta_normal,
                      beta_dysplastic_deg=args.beta_dysplastic, gamma_deg=args.gamma,
                      r_mm=args.r_mm, time_column=tcol)
    if args.json:
        print(json.dumps(out, indent=1, ensure_ascii=False))
        return 0
    print(f"{tcol:>8} {'R/W_B':>6} {'pmax/W_B normal':>16} {'pmax/W_B dysplastic':>20}  [m^-2]")
    for s in out["samples"]:
        def cell(o: dict[str, Any]) -> str:
            return f"{o['pmax_bw']:.0f}" if o["valid"] else o["reason"]
        r = f"{s['R_bw']:.3f}" if s["R_bw"] is not None else "-"
        print(f"{s['t']!s:>8} {r:>6} {cell(s['normal']):>16} {cell(s['dysplastic']):>20}")
    for k, m in out["maxima"].items():
        if m:
            print(f"max {k}: {m['value']:.3f} at {tcol} = {m['t']:g}")
    return 0
