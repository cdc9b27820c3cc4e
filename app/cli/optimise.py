"""``hipstress optimise``: the static-optimisation muscle models from the command line.

``--criterion ID`` solves one criterion, ``--all`` every criterion of the registry (the
equivalent of Daniel 2004, Tab. 5.1); ``--model all`` runs both muscle models. With
``--json`` one result is printed as an object and several as a list of objects with the
keys ``model``, ``criterion``, ``R_components_bw`` ([x, y, z], model frame),
``R_bw``, ``theta_R_deg``, ``synergism_index``, ``muscle_forces_N`` (name → force),
``muscle_stresses_MPa``, ``residual`` [N·m], ``objective``, ``method``,
``global_optimum``, ``solve_time_s``, ``status`` and ``body_weight_n``. On the reference
geometry every result also carries ``published``: the row of Daniel 2004, Tab. 5.1
(``R_components_bw``, ``R_bw``, ``synergism_index`` as printed), ``reproduced`` (R_x,
R_y, R_z and |R| within 0.02 W_B), ``S_reproduced`` (S within 0.1), the two tolerances
and ``reason`` (why not, or null). An unknown model or criterion, bad radiograph
parameters, or a failed solve exit with code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from hipmodel.optimisation import OptimisationResult

__all__ = ["register", "EXIT_INVALID"]

#: Exit code for bad input and for failed solves.
EXIT_INVALID = 2

_MODEL_CHOICES = ("9", "27", "all")
_GEOMETRY = (("l_mm", "interhip distance l"), ("c_mm", "pelvic width C"),
             ("h_mm", "pelvic height H"), ("z_mm", "trochanter position z"),
             ("x_mm", "trochanter position x"))


def register(sub: Any) -> None:
    """Add the ``optimise`` sub-command."""
    p = sub.add_parser(
        "optimise",
        help="muscle forces and hip force from a static-optimisation criterion",
        description="Static optimisation of the 9- or 27-muscle hip model in one-legged "
                    "stance (reference geometry unless the radiograph parameters are given).",
    )
    p.add_argument("--model", default="9", help="muscle model: 9, 27 or all (default 9)")
    p.add_argument("--criterion", help="criterion id, e.g. F1, sigma2, gto_nonlin1")
    p.add_argument("--all", action="store_true", help="every criterion")
    for name, label in _GEOMETRY:
        p.add_argument(f"--{name.replace('_', '-')}", type=float, dest=name,
                       help=f"{label} [mm] (patient scaling; give all five or none)")
    p.add_argument("--body-weight-n", type=float, default=800.0,
                   help="body weight W_B [N] (default 800)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=_run)


def _fail(args: argparse.Namespace, kind: str, field: str | None, message: str) -> int:
    print(f"hipstress optimise: {message}", file=sys.stderr)
    if args.json:
        print(json.dumps({"error": {"kind": kind, "field": field, "message": message}},
                         ensure_ascii=False))
    return EXIT_INVALID


def _run(args: argparse.Namespace) -> int:
    # Tiny problems: a multi-threaded BLAS only adds contention (effective when numpy is
    # not imported yet, as in the console script).
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from hipmodel import InputRangeError
    from hipmodel.optimisation import (
        CRITERIA,
        OptimisationError,
        PatientGeometry,
        equilibrium_problem,
        optimise,
    )

    model = str(args.model)
    if model not in _MODEL_CHOICES:
        return _fail(args, "invalid_input", "model",
                     f"unknown model {model!r}; valid: {', '.join(_MODEL_CHOICES)}")
    if args.all == (args.criterion is not None):
        return _fail(args, "invalid_input", "criterion",
                     "give either --criterion ID or --all")
    if args.criterion is not None and args.criterion not in CRITERIA:
        return _fail(args, "invalid_input", "criterion",
                     f"unknown criterion {args.criterion!r}; valid: {', '.join(CRITERIA)}")
    values = [getattr(args, name) for name, _ in _GEOMETRY]
    geometry = None
    try:
        if any(v is not None for v in values):
            if any(v is None for v in values):
                return _fail(args, "invalid_input", "geometry",
                             "give all five of --l-mm, --c-mm, --h-mm, --z-mm, --x-mm, "
                             "or none")
            geometry = PatientGeometry(*(v * 1e-3 for v in values))
        if not (math.isfinite(args.body_weight_n) and args.body_weight_n > 0):
            return _fail(args, "invalid_input", "body_weight_n",
                         f"body weight must be a positive force in N, "
                         f"{args.body_weight_n:g} was given")
        models = ["9", "27"] if model == "all" else [model]
        criteria = list(CRITERIA) if args.all else [args.criterion]
        results: list[OptimisationResult] = []
        for m in models:
            problem = equilibrium_problem(m, geometry=geometry, body_weight=args.body_weight_n)
            results.extend(optimise(problem, c) for c in criteria)
    except InputRangeError as exc:
        return _fail(args, "invalid_input", exc.field, str(exc))
    except OptimisationError as exc:
        # reason: "infeasible", "solver_failed" or "check_failed"; field: the criterion.
        return _fail(args, exc.reason, exc.criterion or None, str(exc))
    if args.json:
        from app.services.research import result_json

        data = [result_json(r, reference=geometry is None) for r in results]
        out: Any = data[0] if len(data) == 1 else data
        print(json.dumps(out, indent=2, ensure_ascii=False))
    else:
        print(summary(results))
    return 0


def summary(results: list[OptimisationResult]) -> str:
    """Human-readable table of results, one line per model and criterion."""
    lines = [f"{'model':>5}  {'criterion':<16} {'R_x':>6} {'R_y':>6} {'R_z':>6} "
             f"{'|R|':>6} {'ϑR°':>6} {'S':>6}  solver"]
    for r in results:
        x, y, z = (float(v) for v in r.R_bw)
        lines.append(
            f"{r.model:>5}  {r.criterion:<16} {x:6.2f} {y:6.2f} {z:6.2f} "
            f"{r.R_bw_magnitude:6.2f} {math.degrees(r.theta_R):6.2f} "
            f"{r.synergism_index:6.2f}  {r.method}"
            + ("" if r.global_optimum else " (best local optimum)"))
    if len(results) == 1:
        r = results[0]
        lines.append("")
        lines.append("muscle forces [N]:")
        for name, f in r.muscle_forces().items():
            lines.append(f"  {name:<30} {f:8.1f}")
        lines.append(f"moment residual {r.residual:.1e} N·m, solved in "
                     f"{r.solve_time * 1e3:.1f} ms")
    lines.append("R/W_B in the model frame: x down, y posterior, z medial; W_B = "
                 f"{results[0].body_weight:g} N")
    return "\n".join(lines)
