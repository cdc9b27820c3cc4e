"""``hipstress analyse`` and ``hipstress stress``: the models from the command line.

Output is either a short human summary or, with ``--json``, the stable JSON contract
(``force.*``, ``stress.*``, ``necrosis_stress``, ``classification``, ``model_version``).
Bad input, or a pelvis the reduction model cannot balance (no force), exits with code 2
and a message naming the field, its unit and range (or the validity condition). A hip
the contact-stress model cannot describe is not refused: its force and centre-edge
criterion are given, the stress criteria "not evaluated" with the reason, and the reading
is incomplete (``classification.complete`` false, exit 0).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from app.core.formatting import fmt_criterion, fmt_quantity

__all__ = ["register", "EXIT_INVALID"]

#: Exit code for bad input and for a pelvis outside the reduction model (no force).
EXIT_INVALID = 2


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--r-mm", type=float, required=True, help="femoral head radius r [mm]")
    p.add_argument("--ce-deg", type=float, required=True, help="centre-edge angle ϑCE [deg]")
    p.add_argument("--weight-kg", type=float, help="body mass [kg] (gives MPa)")
    p.add_argument("--necrosis-theta-deg", type=float,
                   help="necrosis centre, polar angle from the vertical [deg]")
    p.add_argument("--necrosis-phi-deg", type=float,
                   help="necrosis centre azimuth, 0 medial, 90 anterior, 180 lateral [deg]")
    p.add_argument("--necrosis-size-deg", type=float, help="necrosis angular radius [deg]")
    p.add_argument("--json", action="store_true", help="print the JSON contract")


def register(sub: Any) -> None:
    """Add the ``analyse`` and ``stress`` sub-commands."""
    a = sub.add_parser("analyse", help="force, stress and reading from radiograph parameters")
    a.add_argument("--l-mm", type=float, required=True, help="interhip distance l [mm]")
    a.add_argument("--c-mm", type=float, required=True, help="pelvic width C [mm]")
    a.add_argument("--h-mm", type=float, required=True, help="pelvic height H [mm]")
    a.add_argument("--z-mm", type=float, required=True, help="trochanter position z [mm]")
    a.add_argument("--x-mm", type=float, required=True, help="trochanter position x [mm]")
    a.add_argument("--side", choices=("left", "right"),
                   help="analysed hip (the numbers are the same; recorded in the output)")
    _add_common(a)
    a.set_defaults(handler=_run, kind="analyse")
    s = sub.add_parser("stress", help="stress and reading from a known force (R/W_B, ϑR)")
    s.add_argument("--force-bw", type=float, required=True, help="|R|/W_B [1]")
    s.add_argument("--theta-r-deg", type=float, required=True,
                   help="inclination of R from the vertical, positive laterally [deg]")
    _add_common(s)
    s.set_defaults(handler=_run, kind="stress")


def _inputs(args: argparse.Namespace) -> dict[str, Any]:
    keys = ["r_mm", "ce_deg", "weight_kg"]
    keys += (["l_mm", "c_mm", "h_mm", "z_mm", "x_mm"] if args.kind == "analyse"
             else ["force_bw", "theta_r_deg"])
    data: dict[str, Any] = {k: getattr(args, k) for k in keys}
    if getattr(args, "side", None) is not None:
        data["side"] = args.side
    nec = (args.necrosis_theta_deg, args.necrosis_phi_deg, args.necrosis_size_deg)
    if any(v is not None for v in nec):
        if any(v is None for v in nec):
            raise _Invalid("necrosis", "give all three of --necrosis-theta-deg, "
                           "--necrosis-phi-deg and --necrosis-size-deg, or none")
        data["necrosis"] = dict(zip(("theta_deg", "phi_deg", "size_deg"), nec, strict=True))
    return data


class _Invalid(Exception):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def _fail(args: argparse.Namespace, kind: str, field: str | None, message: str) -> int:
    print(f"hipstress {args.kind}: {message}", file=sys.stderr)
    if args.json:
        print(json.dumps({"error": {"kind": kind, "field": field, "message": message}}))
    return EXIT_INVALID


def _run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from app.schemas.inputs import ForceInputs, HipInputs
    from app.services.compute import compute, compute_force
    from hipmodel import InputRangeError, ModelDomainError

    try:
        data = _inputs(args)
        if args.kind == "analyse":
            result = compute(HipInputs(**data))
        else:
            result = compute_force(ForceInputs(**data))
    except _Invalid as exc:
        return _fail(args, "invalid_input", exc.field, str(exc))
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err["loc"])
        msg = str(err["msg"]).removeprefix("Value error, ")
        return _fail(args, "invalid_input", field, msg)
    except InputRangeError as exc:
        return _fail(args, "invalid_input", exc.field, str(exc))
    except ModelDomainError as exc:
        return _fail(args, "outside_model_validity", exc.reason, str(exc))
    result["inputs"] = data
    if args.json:
        print(json.dumps(result, indent=2, ensure_ascii=False))
    else:
        side = data.get("side")
        print((f"{side} hip\n" if side else "") + summary(result))
    return 0


def summary(result: dict[str, Any]) -> str:
    """Short human-readable summary of a result of the JSON contract, rounded as on the
    pages (:mod:`app.core.formatting`)."""
    f, s = result["force"], result["stress"]
    q = fmt_quantity
    lines = [f"R/W_B = {q('R_bw', f['R_bw'])}    ϑR = {q('theta_R_deg', f['theta_R_deg'])}°"]
    if s.get("valid", True):
        lines += [
            f"stress pole Θ = {q('pole_theta_deg', s['pole_theta_deg'])}°"
            + ("" if s["pole_in_weight_bearing_area"]
               else " (outside the weight-bearing area)"),
            f"p_max/W_B = {q('pmax_bw', s['pmax_bw'])} m⁻²"
            + (f"  ({q('pmax_mpa', s['pmax_mpa'])} MPa)" if "pmax_mpa" in s else ""),
            f"G_p/W_B = {q('gradient_index_bw', s['gradient_index_bw'])} m⁻³    "
            f"ϑ_F = {q('functional_angle_deg', s['functional_angle_deg'])}°",
        ]
    else:
        lines.append(f"stress: not computed — {s.get('message') or s.get('reason')}")
    n = result.get("necrosis_stress")
    if n is not None:
        if n["valid"]:
            lines.append(f"with necrosis: Θ = {q('pole_theta_deg', n['pole_theta_deg'])}°, "
                         f"p_max/W_B = {q('pmax_bw', n['pmax_bw'])} m⁻²"
                         + (f" ({q('pmax_mpa', n['pmax_mpa'])} MPa)" if "pmax_mpa" in n
                            else ""))
        else:
            lines.append(f"with necrosis: not computed — {n['message']}")
    c = result["classification"]
    head = " of the necrotic head" if c["basis"] == "necrosis" else ""
    lines.append(f"reading{head}: {c.get('headline') or c['overall'].replace('_', ' ')}"
                 + ("" if c["complete"] else " (incomplete)"))
    for k in c["criteria"]:
        if not k["evaluated"]:
            value = "not evaluated: " + str(k["reason"])
        else:
            value = (f"{fmt_criterion(k['unit'], k['value'])} "
                     f"{k['category'].replace('_', ' ')}")
            if k.get("against"):
                value += f" ({k['against']})"
        normal = f"; normal: {k['normal_range']}" if k.get("normal_range") else ""
        lines.append(f"  {k['name'].replace('_', ' ')}: {value}  [{k['rule']}{normal}]")
    ci = result.get("classification_intact")
    if ci is not None:
        lines.append(f"intact head (for comparison): {ci['overall'].replace('_', ' ')}")
    lines.append(c["note"])
    lines.append(f"model: {result['model_version']}")
    return "\n".join(lines)
