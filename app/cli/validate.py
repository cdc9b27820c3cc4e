"""``hipstress validate``: the reduction model against in-vivo hip forces.

``--landmarks DIR`` names an OrthoLoad folder (per subject ``<S>_PelvisLandmarks.fcsv``,
``<S>_FemurLandmarks.fcsv`` and ``<S>_<ACTIVITY>.xml``; Bergmann 2016 via the
HipJointForceModel project, EUPL-1.2). For every subject the radiograph parameters come
from the CT landmarks (docs/validation.md), the reduction model predicts |R|/W_B and the
prediction is compared with the measured force; every static-optimisation criterion of the
9- and 27-muscle models and the baselines (a leave-one-out constant, the reference pelvis,
and the mean of the ``--train`` folder, by default the shipped subjects) are scored the
same way. ``--json`` prints the object of :func:`app.services.validation.report_json`:
``subjects`` (``name, side, l_mm, c_mm, h_mm, z_mm, x_mm, R_bw_predicted, R_bw_measured,
error_pbw``), ``n``, ``excluded``, ``mae_pbw``, ``rmse_pbw``, ``bias_pbw``,
``correlation``, ``reference``, ``baselines``, ``models`` and ``verdict``. A missing,
unreadable or incomplete folder exits with code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "EXIT_INVALID"]

#: Exit code for a missing, unreadable or incomplete folder.
EXIT_INVALID = 2


def register(sub: Any) -> None:
    """Add the ``validate`` sub-command."""
    p = sub.add_parser(
        "validate",
        help="reduction model against in-vivo hip forces (OrthoLoad)",
        description="Predict |R|/W_B of every subject of an OrthoLoad folder from its CT "
                    "landmarks and compare it with the force measured in vivo.",
    )
    p.add_argument("--landmarks", type=Path, metavar="DIR",
                   help="folder with <S>_PelvisLandmarks.fcsv, <S>_FemurLandmarks.fcsv, "
                        "<S>_<ACTIVITY>.xml (default: the five subjects shipped in the "
                        "package)")
    p.add_argument("--activity", default="OLS",
                   help="activity of the measured force: OLS (one-legged stance, default), "
                        "LW, SU")
    p.add_argument("--train", type=Path, metavar="DIR", default=None,
                   help="folder whose mean measured force is the constant baseline "
                        "(default: the shipped subjects)")
    p.add_argument("--reduction-only", action="store_true",
                   help="score only the reduction model and the reference pelvis "
                        "(fast; no muscle models, no constant baselines)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from app.importers.orthoload import OrthoLoadError
    from app.services.validation import report_json, shipped_dir, validate

    train = args.train if args.train is not None else shipped_dir()
    if args.landmarks is None:
        args.landmarks = shipped_dir()
    try:
        report = validate(args.landmarks, args.activity, all_models=not args.reduction_only,
                          train=train)
    except OrthoLoadError as exc:
        print(f"hipstress validate: {exc}", file=sys.stderr)
        if args.json:
            print(json.dumps({"error": {"kind": "invalid_input", "field": "landmarks",
                                        "message": str(exc)}}))
        return EXIT_INVALID
    if not report.rows:
        message = f"no subject in {args.landmarks} has a measurement of {args.activity}"
        print(f"hipstress validate: {message}", file=sys.stderr)
        if args.json:
            print(json.dumps({"error": {"kind": "invalid_input", "field": "activity",
                                        "message": message}}))
        return EXIT_INVALID
    if args.json:
        print(json.dumps(report_json(report), indent=2, ensure_ascii=False))
    else:
        print(summary(report))
    return 0


def summary(report: Any) -> str:
    """Human-readable table: one line per subject, then the errors."""
    from app.importers.orthoload import ATTRIBUTION

    lines = [f"{'subject':<8} {'l':>6} {'C':>6} {'H':>6} {'z':>6} {'x':>6}  "
             f"{'|R| model':>9} {'measured':>9} {'error':>7}",
             f"{'':<8} {'[mm]':>6} {'[mm]':>6} {'[mm]':>6} {'[mm]':>6} {'[mm]':>6}  "
             f"{'[W_B]':>9} {'[W_B]':>9} {'[%BW]':>7}"]
    for r in report.rows:
        g = r.geometry_mm
        lines.append(f"{r.name:<8} {g['l']:6.1f} {g['C']:6.1f} {g['H']:6.1f} {g['z']:6.1f} "
                     f"{g['x']:6.1f}  {r.predicted_bw:9.3f} {r.measured_bw:9.3f} "
                     f"{r.error_pbw:+7.1f}")
    s, rs = report.summary, report.reference_summary
    lines.append(f"landmark geometry: MAE {s.mae_pbw:.1f} %BW, RMSE {s.rmse_pbw:.1f} %BW, "
                 f"mean error {s.bias_pbw:+.1f} %BW")
    lines.append(f"reference pelvis:  MAE {rs.mae_pbw:.1f} %BW, RMSE {rs.rmse_pbw:.1f} %BW, "
                 f"mean error {rs.bias_pbw:+.1f} %BW")
    for e in report.excluded:
        lines.append(f"left out: {e['name']} ({e['reason']})")
    if report.scores:
        lines.append("")
        lines.append(f"{'model or baseline':<58} {'n':>2} {'MAE':>6} {'RMSE':>6} "
                     f"{'bias':>6} {'r':>6} {'p':>6}")
        for sc in sorted(report.scores, key=lambda s: (s.kind != "baseline", s.mae_pbw)):
            r = "–" if sc.r is None else f"{sc.r:.2f}"
            pv = "–" if sc.p is None else f"{sc.p:.3f}"
            lines.append(f"{sc.label[:58]:<58} {sc.n:>2} {sc.mae_pbw:6.1f} "
                         f"{sc.rmse_pbw:6.1f} {sc.bias_pbw:+6.1f} {r:>6} {pv:>6}")
        lines.append(report.verdict["text"])
    lines.append(ATTRIBUTION)
    return "\n".join(lines)
