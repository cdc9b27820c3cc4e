"""``hipstress check``: find stored text that breaks the input rules (lone surrogates,
NUL, control characters — rows written before the rules held), and with ``--repair``
fix it (:func:`app.core.stored_text.scan`).

Exit code 0 when nothing is wrong (or everything found was repaired), 1 when rows break
the rules and were not repaired (audit rows are never rewritten: the trail is
append-only).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the ``check`` sub-command."""
    p = sub.add_parser(
        "check",
        help="find (and --repair) stored text breaking the input rules",
        description="Scan every text and JSON column of the database for lone "
                    "surrogates, NUL and control characters; --repair replaces a lone "
                    "surrogate by U+FFFD and removes the others.")
    p.add_argument("--repair", action="store_true", help="rewrite the values found")
    p.add_argument("--json", action="store_true", help="print the findings as JSON")
    p.add_argument("--database-url", help="default: HIPSTRESS_DATABASE_URL")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from app.core.config import get_settings
    from app.core.db import Database
    from app.core.stored_text import scan

    db = Database(args.database_url or get_settings().database_url)
    try:
        with db.session() as session:
            findings = scan(session, repair=args.repair)
    finally:
        db.dispose()
    if args.json:
        print(json.dumps([{"table": f.table, "id": f.row_id, "column": f.column,
                           "problem": f.problem, "repaired": f.repaired}
                          for f in findings], indent=2))
    else:
        for f in findings:
            state = "repaired" if f.repaired else "NOT repaired"
            print(f"{f.table} #{f.row_id} {f.column}: {f.problem} ({state})")
        left = sum(not f.repaired for f in findings)
        print(f"{len(findings)} value(s) breaking the text rules, {left} left"
              + ("" if args.repair or not findings else " (run with --repair to fix)"))
    return 1 if any(not f.repaired for f in findings) else 0
