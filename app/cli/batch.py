"""``hipstress batch``: a series of hips from a CSV or XLSX file.

``hipstress batch IN.csv|IN.xlsx -o OUT.csv|OUT.xlsx [--stats STATS.json] [--plots DIR]
[--store --user NAME]`` writes one output row per input row (see
:mod:`app.services.batch`), the statistics of :mod:`app.services.study_stats` as JSON,
and the study figures as SVG and PDF. Bad rows are reported in the output and counted on
standard error; an unreadable file or bad arguments exit with code 2. ``--store`` writes
the good rows as analyses into the configured database (``HIPSTRESS_DATABASE_URL``),
through the services and audited with channel ``cli``, in transactions of
:data:`~app.services.batch.CHUNK_ROWS` rows; the file's SHA-256 and the user make the
run, so a rerun of the same file (after a crash) stores only the rows not yet stored.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

__all__ = ["register", "EXIT_INVALID"]

#: Exit code for an unreadable file and bad arguments.
EXIT_INVALID = 2
_FORMATS = {".csv": "csv", ".xlsx": "xlsx"}


def register(sub: Any) -> None:
    """Add the ``batch`` sub-command."""
    b = sub.add_parser("batch", help="analyse a CSV/XLSX file of hips, one row per hip",
                       description="Analyse every row of a CSV or XLSX file (columns l_mm, "
                       "c_mm, h_mm, z_mm, x_mm, r_mm, ce_deg; optional identifier, group, "
                       "weight_kg, necrosis_theta_deg, necrosis_phi_deg, necrosis_size_deg; "
                       "other columns are carried through).")
    b.add_argument("input", type=Path, help="input table (.csv or .xlsx)")
    b.add_argument("-o", "--output", type=Path, required=True,
                   help="output table (.csv or .xlsx)")
    b.add_argument("--stats", type=Path, help="write the statistics as JSON to this file")
    b.add_argument("--plots", type=Path, help="write the figures (SVG and PDF) into this "
                   "directory")
    b.add_argument("--store", action="store_true",
                   help="store the good rows as analyses in the configured database")
    b.add_argument("--user", help="account the stored analyses are recorded under "
                   "(required with --store)")
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.set_defaults(handler=_run)


def _fail(message: str) -> int:
    print(f"hipstress batch: {message}", file=sys.stderr)
    return EXIT_INVALID


def _run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from app.services import batch

    fmt = _FORMATS.get(args.output.suffix.lower())
    if fmt is None:
        return _fail(f"the output must end in .csv or .xlsx: {args.output}")
    if args.store and not args.user:
        return _fail("--store needs --user NAME (the account the analyses belong to)")
    try:
        size = args.input.stat().st_size
        if size > batch.MAX_BYTES:
            raise batch.BatchFileError(
                f"the file is larger than {batch.MAX_BYTES // (1024 * 1024)} MB")
        data = args.input.read_bytes()
        table = batch.read_table(data, args.input.name)
    except OSError as exc:
        return _fail(f"cannot read {args.input}: {exc.strerror or exc}")
    except batch.BatchFileError as exc:
        return _fail(f"{args.input}: {exc.message}")
    with tqdm(total=len(table.rows), unit="rows", desc="analysing", file=sys.stderr,
              disable=True if args.no_progress else None) as bar:
        def progress(done: int, total: int) -> None:
            bar.update(done - bar.n)

        run = batch.run_batch(table, progress=progress)
    if args.store:
        code = _store(args, run, batch.file_digest(data))
        if code:
            return code
    try:
        args.output.write_bytes(batch.write_table(run, fmt))
        if args.stats is not None or args.plots is not None:
            from app.services.study_stats import study_statistics

            statistics = study_statistics(run)
            if args.stats is not None:
                args.stats.write_text(json.dumps(statistics, indent=2, ensure_ascii=False),
                                      encoding="utf-8")
            if args.plots is not None:
                _plots(run, statistics, args.plots)
    except OSError as exc:
        return _fail(f"cannot write: {exc}")
    print(f"{len(run.rows)} rows: {run.n_ok} ok, {run.n_error} with errors → {args.output}",
          file=sys.stderr)
    return 0


def _plots(run: Any, statistics: dict[str, Any], directory: Path) -> None:
    from app.figures.study import study_figure_bytes
    from app.services.study_stats import study_figures

    directory.mkdir(parents=True, exist_ok=True)
    for stem, fig in study_figures(run, statistics).items():
        for fmt in ("svg", "pdf"):
            (directory / f"{stem}.{fmt}").write_bytes(study_figure_bytes(fig, fmt))


def _store(args: argparse.Namespace, run: Any, digest: str) -> int:
    """Store the good rows; the bar counts the rows committed (a rerun of the same file
    after a crash starts where the committed rows end)."""
    from tqdm import tqdm

    from app.core.config import get_settings
    from app.core.db import Database
    from app.services.batch import BatchFileError, store_rows
    from app.services.errors import DomainError
    from app.services.users import get_user

    db = Database(get_settings().database_url)
    db.migrate()
    try:
        with db.session() as session:
            try:
                user = get_user(session, args.user)
            except DomainError as exc:
                return _fail(exc.message)
            with tqdm(total=run.n_ok, unit="rows", desc="stored", file=sys.stderr,
                      disable=True if args.no_progress else None) as bar:
                summary = store_rows(session, run, user=user, channel="cli", digest=digest,
                                     file_name=args.input.name,
                                     progress=lambda done, total: bar.update(done - bar.n))
    except BatchFileError as exc:
        return _fail(exc.message)
    finally:
        db.dispose()
    already = (f"; {summary.already} rows were stored before by this run and not again"
               if summary.already else "")
    print(f"run {summary.run_id}: stored {summary.analyses} analyses "
          f"({summary.patients_created} new patients, {summary.without_patient} without a "
          f"patient) in {summary.transactions} transactions{already}", file=sys.stderr)
    return 0
