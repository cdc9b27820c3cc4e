"""The batch page: upload a CSV or XLSX table of hips, get the table, the statistics of
the clinical study and its figures (researchers and clinicians).

``GET /batch`` shows the form; ``POST /batch`` (multipart: ``file``, optional ``store``)
runs :func:`app.services.batch.run_batch` and renders the result, or 422 with the reason
for a file that cannot be read. The run is kept in this process for an hour (the last
:data:`KEEP_RUNS` runs of each user, and no more than :data:`KEEP_BYTES` of them all, by an
estimate of their memory, the user holding the most giving up their oldest first; a single
larger run is kept alone: one user's runs never evict another's by number, and by size
only when that other holds more) so that its files can be saved:
``/batch/{token}/results.csv``, ``results.xlsx``, ``stats.json`` and
``plots/{name}.svg|.pdf``, for its author only.
"""

from __future__ import annotations

import json
import secrets
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import APIRouter, Path, Request
from fastapi.responses import Response
from markupsafe import Markup
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile

from app.api.deps import PageUser, SessionDep
from app.core.numbers import whole_number
from app.services import batch as batch_service
from app.services.study_stats import QUANTITIES, study_figures, study_statistics
from app.web.render import attachment, check_csrf, error_page, render

__all__ = ["router", "KEEP_RUNS", "KEEP_BYTES", "SHOWN_ROWS"]

router = APIRouter(include_in_schema=False)

#: Runs kept for their downloads (per user and process), and for how long [s].
KEEP_RUNS = 8
KEEP_SECONDS = 3600
#: Memory of the kept runs together [bytes, estimated by :func:`_run_bytes`].
KEEP_BYTES = 256 * 1024 * 1024
#: Measured memory of one output row without its text (tracemalloc, 20,000 rows).
_ROW_BYTES = 1500
#: Rows of the table shown on the page (all rows are in the files); error rows are
#: always shown, up to this many too.
SHOWN_ROWS = 200

Token = Annotated[str, Path(pattern=r"^[A-Za-z0-9_-]{16,64}$")]


@dataclass
class _Kept:
    user_id: int
    at: float
    name: str
    run: batch_service.BatchRun
    statistics: dict[str, Any]
    figures: dict[str, Any]
    size: int = 0
    stored: batch_service.StoreSummary | None = None


def _run_bytes(run: batch_service.BatchRun) -> int:
    """Estimated memory of ``run`` [bytes]: a fixed amount per row and its text."""
    n = 0
    for r in run.rows:
        n += _ROW_BYTES + sum(len(c) for c in (r.identifier, r.group, r.error, r.note) if c)
        n += sum(len(c) for c in (*r.given, *r.extra) if isinstance(c, str))
    return n


_RUNS: OrderedDict[str, _Kept] = OrderedDict()
_LOCK = threading.Lock()


def _keep(kept: _Kept) -> str:
    token = secrets.token_urlsafe(18)
    with _LOCK:
        now = time.monotonic()
        for t in [t for t, k in _RUNS.items() if now - k.at > KEEP_SECONDS]:
            del _RUNS[t]
        _RUNS[token] = kept
        mine = [t for t, k in _RUNS.items() if k.user_id == kept.user_id]  # oldest first
        for t in mine[:max(0, len(mine) - KEEP_RUNS)]:
            del _RUNS[t]
        while len(_RUNS) > 1 and sum(k.size for k in _RUNS.values()) > KEEP_BYTES:
            held: dict[int, int] = {}
            for k in _RUNS.values():
                held[k.user_id] = held.get(k.user_id, 0) + k.size
            heaviest = max(held, key=held.__getitem__)
            others = [t for t in _RUNS if t != token]
            victim = next((t for t in others if _RUNS[t].user_id == heaviest), others[0])
            del _RUNS[victim]
    return token


def _kept(token: str, user: Any) -> _Kept | None:
    with _LOCK:
        k = _RUNS.get(token)
    if k is None or k.user_id != user.id or time.monotonic() - k.at > KEEP_SECONDS:
        return None
    return k


def _context(user: Any, **extra: Any) -> dict[str, Any]:
    return {"max_rows": batch_service.MAX_ROWS,
            "max_mb": batch_service.MAX_BYTES // (1024 * 1024),
            "max_store": batch_service.MAX_STORE_ROWS, "required": batch_service.REQUIRED,
            "optional": batch_service.OPTIONAL, "with_patients": user.may_see_patients,
            "error": None, **extra}


@router.get("/batch")
def batch_page(request: Request, user: PageUser) -> Response:
    """The upload form."""
    return render(request, "batch.html", _context(user))


async def _upload(request: Request) -> tuple[dict[str, Any], bytes | None, str, str | None]:
    """Form fields, the file's bytes and name, or a message (too large, no file)."""
    length = whole_number(request.headers.get("content-length"))
    if length is not None and length > batch_service.MAX_BYTES + 65536:
        return {}, None, "", (f"the file is larger than "
                              f"{batch_service.MAX_BYTES // (1024 * 1024)} MB")
    form = await request.form(max_files=1, max_fields=10)
    fields = {k: v for k, v in form.items() if isinstance(v, str)}
    upload = form.get("file")
    if not isinstance(upload, UploadFile) or not upload.filename:
        return fields, None, "", "choose a CSV or XLSX file to upload"
    data = await upload.read(batch_service.MAX_BYTES + 1)
    await form.close()
    if len(data) > batch_service.MAX_BYTES:
        return fields, None, upload.filename, (
            f"the file is larger than {batch_service.MAX_BYTES // (1024 * 1024)} MB")
    return fields, data, upload.filename, None


def _compute(user: Any, session: Any, data: bytes, name: str, store: bool) -> _Kept:
    table = batch_service.read_table(data, name)
    run = batch_service.run_batch(table)
    summary = None
    if store:
        summary = batch_service.store_rows(session, run, user=user, channel="web",
                                           digest=batch_service.file_digest(data),
                                           file_name=name)
    statistics = study_statistics(run)
    return _Kept(user.id, time.monotonic(), name, run, statistics,
                 study_figures(run, statistics), _run_bytes(run), summary)


@router.post("/batch")
async def batch_run(request: Request, user: PageUser, session: SessionDep) -> Response:
    """Run the uploaded file; 422 (with the form again) when it cannot be read."""
    fields, data, name, message = await _upload(request)
    check_csrf(request, fields.get("csrf_token"))
    store = fields.get("store") == "on"
    if data is None:
        return render(request, "batch.html", _context(user, error=message), 422)
    try:
        kept = await run_in_threadpool(_compute, user, session, data, name, store)
    except batch_service.BatchFileError as exc:
        return render(request, "batch.html",
                      _context(user, error=f"{_short(name)}: {exc.message}"), 422)
    token = _keep(kept)
    svgs = await run_in_threadpool(_svgs, kept.figures)
    return render(request, "batch.html", _context(user, **_result_context(kept, token, svgs)))


def _short(name: str, limit: int = 80) -> str:
    return name if len(name) <= limit else name[:limit] + "…"


def _svgs(figures: dict[str, Any]) -> dict[str, Markup]:
    from app.figures.study import study_figure_bytes

    out = {}
    for stem, fig in figures.items():
        svg = study_figure_bytes(fig, "svg").decode()
        out[stem] = Markup(svg[svg.index("<svg"):])  # our own SVG, inline without prolog
    return out


def _result_context(kept: _Kept, token: str, svgs: dict[str, Markup]) -> dict[str, Any]:
    run = kept.run
    errors = [r for r in run.rows if not r.ok][:SHOWN_ROWS]
    first = run.rows[:SHOWN_ROWS]
    shown_errors = [r for r in errors if r not in first]
    return {"run": run, "token": token, "name": kept.name, "stats": kept.statistics,
            "figures": svgs, "quantities": QUANTITIES, "rows": first,
            "more_errors": shown_errors, "columns": batch_service.RESULT_COLUMNS,
            "summary": kept.stored}


@router.get("/batch/{token}/{filename}")
def batch_file(request: Request, token: Token, filename: str, user: PageUser) -> Response:
    """A file of a kept run: ``results.csv``, ``results.xlsx`` or ``stats.json``."""
    kept = _kept(token, user)
    if kept is None:
        return error_page(request, 404, "this batch run is no longer kept; upload the file "
                          "again")
    stem = kept.name.rsplit(".", 1)[0] or "batch"
    if filename == "results.csv":
        return attachment(batch_service.write_csv(kept.run), "text/csv; charset=utf-8",
                          f"{stem}-results.csv")
    if filename == "results.xlsx":
        return attachment(batch_service.write_xlsx(kept.run), "application/vnd."
                          "openxmlformats-officedocument.spreadsheetml.sheet",
                          f"{stem}-results.xlsx")
    if filename == "stats.json":
        body = json.dumps(kept.statistics, indent=2, ensure_ascii=False).encode()
        return attachment(body, "application/json", f"{stem}-stats.json")
    return error_page(request, 404, "no such file (results.csv, results.xlsx, stats.json)")


@router.get("/batch/{token}/plots/{stem}.{fmt}")
def batch_plot(request: Request, token: Token, stem: str, fmt: str,
               user: PageUser) -> Response:
    """One figure of a kept run as SVG or PDF."""
    from app.figures.study import study_figure_bytes

    kept = _kept(token, user)
    if kept is None or stem not in kept.figures or fmt not in ("svg", "pdf"):
        return error_page(request, 404, "no such figure")
    media = "image/svg+xml" if fmt == "svg" else "application/pdf"
    return attachment(study_figure_bytes(kept.figures[stem], fmt), media, f"{stem}.{fmt}")
