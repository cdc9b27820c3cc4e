"""``hipstress cup [IN.csv | --force FX FY FZ] [--json]``: the physiognomic cup (§8).

A cup with a fixed non-weight-bearing hole (``--hole-size``, ``--hole-theta`` from the
cup's pole, ``--hole-phi`` from the medial meridian, degrees; defaults: a medial hole
ϑ0 20°, ϑH 40°, φH 0°) against the intact cup, for one force on the femoral head
(``--force``, pelvic frame of Bergmann 2001, % body weight) or an activity (IN.csv in the
format of ``hipstress activity``, docs/activity.md). Orientation β 49.4°, γ 70.3°
(``--beta``, ``--gamma``), r 27 mm (``--r-mm``). ``--json`` prints the JSON of
``POST /api/v1/cup`` (without ``inputs``). Bad input, or one force outside the model's
validity, exits 2 (with ``--json``: ``{"error": {kind, field, message}}``); over an
activity such samples are marked and the rest computed.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]

EXIT_INVALID = 2


def register(sub: Any) -> None:
    """Add the ``cup`` sub-command."""
    from app.services.cup import DEFAULTS

    p = sub.add_parser("cup", help="cup with a fixed hole against the intact cup",
                       description="Physiognomic acetabular cup: a cup with a fixed "
                                   "non-weight-bearing hole against the intact cup, for one "
                                   "force or an activity (docs/cup.md).")
    p.add_argument("input", type=Path, nargs="?", metavar="IN.csv",
                   help="force series (activity CSV); or give --force")
    p.add_argument("--force", type=float, nargs=3, metavar=("FX", "FY", "FZ"),
                   help="one force on the femoral head, pelvic frame [%% BW]")
    p.add_argument("--hole-size", type=float, default=DEFAULTS.hole_size_deg, metavar="DEG",
                   help="angular radius of the hole ϑ0 [deg]")
    p.add_argument("--hole-theta", type=float, default=DEFAULTS.hole_theta_deg,
                   metavar="DEG", help="centre of the hole from the cup's pole ϑH [deg]")
    p.add_argument("--hole-phi", type=float, default=DEFAULTS.hole_phi_deg, metavar="DEG",
                   help="azimuth of the centre from the medial meridian φH [deg]")
    p.add_argument("--beta", type=float, default=DEFAULTS.beta_deg, metavar="DEG")
    p.add_argument("--gamma", type=float, default=DEFAULTS.gamma_deg, metavar="DEG")
    p.add_argument("--r-mm", type=float, default=DEFAULTS.r_mm, metavar="MM")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=_run)


def _fail(args: argparse.Namespace, kind: str, field: str | None, message: str) -> int:
    print(f"hipstress cup: {message}", file=sys.stderr)
    if args.json:
        print(json.dumps({"error": {"kind": kind, "field": field, "message": message}},
                         ensure_ascii=False))
    return EXIT_INVALID


def _line(label: str, s: dict[str, Any]) -> str:
    def c(o: dict[str, Any]) -> str:
        if not o["valid"]:
            return o["reason"]
        return f"{o['pmax_bw']:.0f} (Θa {o['pole_theta_a_deg']:.1f}°)"
    change = f"{s['pmax_change_pct']:+.2f} %" if s["pmax_change_pct"] is not None else "-"
    return f"{label:>8} {c(s['intact']):>24} {c(s['with_hole']):>32} {change:>9}"


def _run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from app.schemas.cup import CupGeometry, CupInputs
    from app.services.activity import ActivityFormatError, parse_csv
    from app.services.cup import compute_activity, compute_force
    from hipmodel.validation import InputRangeError, ModelDomainError

    geo = {"hole": {"size_deg": args.hole_size, "theta_deg": args.hole_theta,
                    "phi_deg": args.hole_phi},
           "beta_deg": args.beta, "gamma_deg": args.gamma, "r_mm": args.r_mm}
    if (args.input is None) == (args.force is None):
        return _fail(args, "invalid_input", "input",
                     "give either IN.csv (an activity) or --force FX FY FZ (one force)")
    try:
        if args.force is not None:
            inp = CupInputs.model_validate({**geo, "force_pbw": list(args.force)})
            assert inp.force_pbw is not None
            out = compute_force(inp.force_pbw, inp.settings())[1]
        else:
            settings = CupGeometry.model_validate(geo).settings()
            t, F, tcol = parse_csv(args.input.read_text(encoding="utf-8"))
            out = compute_activity(t, F, settings, tcol)[1]
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        return _fail(args, "invalid_input", field,
                     str(err["msg"]).removeprefix("Value error, "))
    except (OSError, UnicodeDecodeError, ActivityFormatError) as exc:
        return _fail(args, "invalid_input", "input", str(exc))
    except InputRangeError as exc:
        return _fail(args, "invalid_input", exc.field, str(exc))
    except ModelDomainError as exc:
        return _fail(args, "outside_model_validity", exc.reason, str(exc))
    except ValueError as exc:  # too many samples
        return _fail(args, "invalid_input", "input", str(exc))
    if args.json:
        print(json.dumps(out, indent=1, ensure_ascii=False))
        return 0
    h = out["settings"]["hole"]
    print(f"hole ϑ0 {h['size_deg']:g}°, centre {h['theta_deg']:g}° from the cup's pole, "
          f"azimuth {h['phi_deg']:g}° from medial; β {args.beta:g}°, γ {args.gamma:g}°, "
          f"r {args.r_mm:g} mm")
    print(f"{'':>8} {'intact p_max/W_B [m^-2]':>24} {'with the hole p_max/W_B [m^-2]':>32} "
          f"{'change':>9}")
    if out["kind"] == "force":
        print(_line("force", out["result"]))
        return 0
    for s in out["samples"]:
        print(_line(f"{s['t']!s}", s))
    for k, m in out["maxima"].items():
        if m:
            print(f"max {k}: {m['value']:.4g} at {out['settings']['time_column']} = {m['t']:g}")
    if out["invalid_samples"]:
        print(f"{out['invalid_samples']} samples outside the model's validity")
    return 0
