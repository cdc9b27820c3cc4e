"""Presentation of a stored analysis: result rows, figures, printable report and PDF (the
JSON/CSV files that other programs read: :mod:`app.services.exports`, re-exported here).

Everything here is derived from the stored record. The pictures depend only on what an
analysis can never change (inputs, results, model version) and the hip's side, and are
drawn once (memory, and the disk cache of :mod:`app.services.figure_cache` that survives
restarts). A PDF is cached in memory under a key read fresh from the database on every
request — the analysis that supersedes it, the patient record's version — so a
correction shows on the old report at once, in every process.
"""

from __future__ import annotations

import gc
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from jinja2 import Environment
from sqlalchemy.orm import Session, object_session

from app.core.formatting import INPUT_LABELS, fmt_quantity
from app.models import Analysis, Patient, User
from app.services import pdf_pool
from app.services.exports import export_csv, export_json, flatten
from app.services.readings import current_results, summary
from app.services.report_figures import (
    _LRU,
    _draw_job,
    _figures_module,
    _OneAtATime,
    _prefetcher,
    figures_for,
    prefetch_figures,
    side_of,
)
from hipmodel.indices import RULES

__all__ = [
    "ResultRow",
    "result_rows",
    "input_rows",
    "input_changes",
    "inputs_of",
    "figures_for",
    "side_of",
    "report_context",
    "report_html",
    "report_pdf",
    "export_json",
    "export_csv",
    "flatten",
    "prefetch_figures",
    "prefetch_report",
    "warm_up",
]

_log = logging.getLogger("hipstress.reports")


@dataclass(frozen=True)
class ResultRow:
    """One line of the result table."""

    key: str
    symbol: str
    label: str
    value: str
    unit: str
    normal: str = ""


#: Results whose normal range the reading defines (:data:`hipmodel.indices.RULES`).
_NORMAL = {"pmax_bw": RULES["peak_stress_normalised"].bound,
           "pmax_mpa": RULES["peak_stress"].bound,
           "gradient_index_bw": RULES["stress_gradient"].bound,
           "gradient_index_mpa_per_m": RULES["stress_gradient"].bound}


def result_rows(results: dict[str, Any], key: str = "stress") -> list[ResultRow]:
    """The headline quantities of a result (``key`` = ``"stress"`` or
    ``"necrosis_stress"`` for the stress block), rounded by the rules of
    :mod:`app.core.formatting`."""
    f = results["force"]
    s = results.get(key) or {}
    rows = [
        ResultRow("R_bw", "R/W_B", "hip joint resultant force",
                  fmt_quantity("R_bw", f["R_bw"]), ""),
        ResultRow("theta_R_deg", "ϑ_R", "inclination of R from the vertical",
                  fmt_quantity("theta_R_deg", f["theta_R_deg"]), "°"),
        ResultRow("pole_theta_deg", "Θ", "position of the stress pole (from the vertical)",
                  fmt_quantity("pole_theta_deg", s.get("pole_theta_deg")), "°"),
        ResultRow("pmax_bw", "p_max/W_B", "peak contact stress, normalised",
                  fmt_quantity("pmax_bw", s.get("pmax_bw")), "m⁻²"),
    ]
    if s.get("pmax_mpa") is not None:
        rows.append(ResultRow("pmax_mpa", "p_max", "peak contact stress",
                              fmt_quantity("pmax_mpa", s["pmax_mpa"]), "MPa"))
    rows.append(ResultRow("gradient_index_bw", "G_p/W_B", "stress-gradient index",
                          fmt_quantity("gradient_index_bw", s.get("gradient_index_bw")),
                          "m⁻³"))
    if s.get("gradient_index_mpa_per_m") is not None:
        rows.append(ResultRow("gradient_index_mpa_per_m", "G_p", "stress-gradient index",
                              fmt_quantity("gradient_index_mpa_per_m",
                                           s["gradient_index_mpa_per_m"]), "MPa/m"))
    rows.append(ResultRow("functional_angle_deg", "ϑ_F", "functional angle",
                          fmt_quantity("functional_angle_deg", s.get("functional_angle_deg")),
                          "°"))
    # With a body mass the peak is judged in MPa; 2912.5 m⁻² is 2 MPa only at 70 kg.
    skip = "pmax_bw" if s.get("pmax_mpa") is not None else ""
    return [replace(r, normal=_NORMAL.get(r.key, "") if r.key != skip else "")
            for r in rows]




def input_rows(inputs: dict[str, Any]) -> list[ResultRow]:
    """The inputs as table rows (necrosis included when given; the analysed hip first
    when ``inputs`` has a ``side`` key, as :func:`inputs_of` gives)."""
    rows = [ResultRow(k, sym, lab, fmt_quantity(k, inputs.get(k)), unit)
            for k, sym, lab, unit in INPUT_LABELS if inputs.get(k) is not None]
    if "side" in inputs:
        rows.insert(0, ResultRow("side", "", "analysed hip",
                                 inputs["side"] or "not recorded", ""))
    n = inputs.get("necrosis")
    if n:
        rows += [
            ResultRow("necrosis_theta_deg", "ϑ_N", "necrosis centre, polar angle",
                      fmt_quantity("theta_deg", n["theta_deg"]), "°"),
            ResultRow("necrosis_phi_deg", "φ_N", "necrosis centre, azimuth",
                      fmt_quantity("phi_deg", n["phi_deg"]), "°"),
            ResultRow("necrosis_size_deg", "ϑ_0", "necrosis angular radius",
                      fmt_quantity("size_deg", n["size_deg"]), "°"),
        ]
    return rows


def inputs_of(a: Analysis) -> dict[str, Any]:
    """The stored inputs with the analysed ``side`` (stored beside them) among them."""
    return {**a.inputs, "side": a.side}


def input_changes(old: dict[str, Any], new: dict[str, Any]) -> list[dict[str, str]]:
    """The inputs a correction changed: ``[{symbol, label, old, new, unit}]`` (a field
    given on one side only shows ``–`` on the other)."""
    before = {r.key: r for r in input_rows(old)}
    after = {r.key: r for r in input_rows(new)}
    out = []
    for key in list(after) + [k for k in before if k not in after]:
        b, a = before.get(key), after.get(key)
        if b is not None and a is not None and b.value == a.value:
            continue
        ref = a or b
        assert ref is not None
        out.append({"symbol": ref.symbol, "label": ref.label, "unit": ref.unit,
                    "old": b.value if b else "–", "new": a.value if a else "–"})
    return out


_pdf_cache = _LRU(64)
_writing = _OneAtATime()
#: Held while a written-ahead PDF is queued or under way (one at a time).
_prefetching = threading.Lock()


def prefetch_report(a: Analysis, user: User, *, new_session: Callable[[], Session],
                    env: Environment, base_dir: Path) -> bool:
    """Write the PDF of ``a`` as ``user`` gets it in the background (after the pictures of
    :func:`prefetch_figures`), so that the PDF a clinician asks for after reading the
    result page comes from the cache rather than from a ≈ 0.4 s render.

    Only with report workers (made in the server, a PDF would hold its GIL), one at a
    time, and only if the workers have nothing else to do when its turn comes (after the
    pictures queued before it): a prefetch delays a report somebody asked for by one job
    at most, and under load there are none. Returns whether one was queued.
    ``new_session`` opens the database session of the background job (the request's is
    closed by then)."""
    session = object_session(a)
    if a.id is None or session is None or not pdf_pool.active():
        return False
    if _pdf_cache.get(_pdf_key(session, a, user)) is not None:
        return False
    if not _prefetching.acquire(blocking=False):
        return False
    analysis_id, user_id = a.id, user.id

    def run() -> None:
        try:
            if not pdf_pool.idle():  # somebody's report came first
                return
            with new_session() as s:
                record, reader = s.get(Analysis, analysis_id), s.get(User, user_id)
                if record is not None and reader is not None:
                    report_pdf(env, s, record, reader, base_dir=base_dir)
                    _log.info("report written ahead", extra={"analysis_id": analysis_id})
        except Exception:  # the click will write it (and report what goes wrong)
            _log.exception("report prefetch failed", extra={"analysis_id": analysis_id})
        finally:
            _prefetching.release()

    try:
        _prefetcher.submit(run)
    except RuntimeError:  # the interpreter is shutting down
        _prefetching.release()
        return False
    return True


def report_context(session: Session, a: Analysis, user: User, *,
                   pngs: bool = True) -> dict[str, Any]:
    """Template context of the report (and the result page): the rows, the reading of
    the hip as it is (with the intact one beside it under a necrosis), the figures and
    the correction links — ``superseded`` (the analysis that corrects this one) and
    ``corrects`` (the one this corrects, with the inputs that changed)."""
    patient = session.get(Patient, a.patient_id) if a.patient_id is not None else None
    superseded = corrects = None
    if a.superseded_by is not None:
        nxt = session.get(Analysis, a.superseded_by)
        superseded = {"id": a.superseded_by,
                      "created_at": nxt.created_at if nxt is not None else None}
    if a.previous_id is not None:
        prev = session.get(Analysis, a.previous_id)
        corrects = {"id": a.previous_id,
                    "created_at": prev.created_at if prev is not None else None,
                    "changes": input_changes(inputs_of(prev), inputs_of(a)) if prev else []}
    return _context(a, patient=patient if user.may_see_patients else None,
                    superseded=superseded, corrects=corrects,
                    figures=figures_for(a, pngs=pngs, side=side_of(session, a)),
                    author=a.author.username if a.author else "")


def _context(a: Analysis, *, patient: Patient | None, superseded: dict[str, Any] | None,
             corrects: dict[str, Any] | None, figures: dict[str, Any],
             author: str) -> dict[str, Any]:
    results = current_results(a.inputs, a.results)
    nec = results.get("necrosis_stress")
    return {
        "analysis": a,
        "patient": patient,
        "inputs": input_rows(inputs_of(a)),
        "side": side_of(None, a),
        "rows": result_rows(results),
        "rows_necrosis": (result_rows(results, "necrosis_stress")
                          if nec and nec.get("valid") else None),
        "necrosis": nec,
        "classification": results["classification"],
        "classification_intact": results.get("classification_intact"),
        "summary": summary(results),
        "superseded": superseded,
        "corrects": corrects,
        "figures": figures,
        "author": author,
    }


def report_html(env: Environment, context: dict[str, Any], *, for_pdf: bool = False) -> str:
    """The printable A4 report as HTML."""
    return env.get_template("report.html").render(**context, for_pdf=for_pdf)


def restricted_url_fetcher(static_dir: Path) -> Any:
    """A WeasyPrint URL fetcher that reads only our own static files and ``data:`` URIs.

    A report shows text that users typed (names, notes); should markup ever slip through,
    ``<img src="file:///etc/passwd">`` or ``http://internal-host/`` must not make the
    server read local files or send requests (SSRF). Anything else is refused: WeasyPrint
    logs a warning and leaves the resource out.

    Parameters
    ----------
    static_dir : Path
        The ``static/`` directory; files below it (after resolving symlinks and ``..``)
        are allowed.
    """
    from urllib.parse import unquote, urlsplit

    from weasyprint.urls import URLFetcher

    root = static_dir.resolve()

    class StaticOnlyFetcher(URLFetcher):
        def __init__(self) -> None:
            super().__init__(allowed_protocols={"file", "data"}, allow_redirects=False)

        def fetch(self, url: str, headers: Any = None) -> Any:
            parts = urlsplit(url)
            scheme = parts.scheme.lower()
            if scheme == "file":
                if parts.netloc not in ("", "localhost"):
                    raise ValueError("only local static files may be read")
                path = Path(unquote(parts.path)).resolve()
                if not path.is_relative_to(root) or not path.is_file():
                    raise ValueError("only HIPSTRESS static files may be read")
            elif scheme != "data":
                raise ValueError("only static files and data: URIs may be read")
            return super().fetch(url, headers)

    return StaticOnlyFetcher()


def _pdf_key(session: Session, a: Analysis, user: User) -> tuple[Any, ...]:
    # Per database and record (tests run several databases in one process), per
    # successor (a correction must show on the old report at once) and per version of
    # the patient record (a FHIR import may fill in a missing field).
    patient = session.get(Patient, a.patient_id) if a.patient_id is not None else None
    return (str(session.get_bind().engine.url), a.id, user.may_see_patients,
            a.superseded_by, patient.updated_at if patient is not None else None)


def report_pdf(env: Environment, session: Session, a: Analysis, user: User, *,
               base_dir: Path) -> bytes:
    """The report as a PDF (WeasyPrint), cached per analysis.

    ``base_dir`` is the directory holding ``static/``: WeasyPrint reads the stylesheet
    from disk instead of requesting it from this server.
    """
    key = _pdf_key(session, a, user)

    def lookup() -> bytes | None:
        cached = _pdf_cache.get(key)
        return bytes(cached) if cached is not None else None

    def make() -> bytes:
        html = report_html(env, report_context(session, a, user), for_pdf=True)
        pdf = pdf_pool.run(_pdf_job, html, str(base_dir), False)
        _pdf_cache.put(key, pdf)
        return bytes(pdf)

    return _writing.get(key, lookup, make)


# WeasyPrint's font configuration (fontconfig and Pango state, with the fonts it has
# loaded) and the parsed report stylesheet, made once per process instead of once per PDF,
# so that the warm-up's fonts serve the first report. Pango's font map is not to be used
# by two threads at once: PDFs are written one at a time (under the GIL they were mostly
# one at a time already).
_pdf_lock = threading.Lock()
_pdf_resources_cache: dict[str, Any] = {}


def _pdf_resources(base_dir: Path) -> tuple[Any, Any, Any]:
    """``(url_fetcher, stylesheet, font_config)`` for ``base_dir`` (hold ``_pdf_lock``)."""
    from weasyprint import CSS
    from weasyprint.text.fonts import FontConfiguration

    css_path = base_dir / "static" / "css" / "report.css"
    stamp = (str(base_dir), css_path.stat().st_mtime_ns)
    cached = _pdf_resources_cache.get("current")
    if cached is None or cached[0] != stamp:
        fetcher = restricted_url_fetcher(base_dir / "static")
        fonts = FontConfiguration()
        css = CSS(filename=str(css_path), url_fetcher=fetcher, font_config=fonts)
        cached = _pdf_resources_cache["current"] = (stamp, (fetcher, css, fonts))
    return cached[1]


def html_to_pdf(html: str, *, base_dir: Path) -> bytes:
    """``html`` (a report) as PDF with the report stylesheet, fetching nothing but the
    files of ``base_dir/static`` and ``data:`` URIs (:func:`restricted_url_fetcher`).

    One WeasyPrint pass: the document is parsed, laid out once (two pages, no
    repagination: the page counters sit in margin boxes, laid out after pagination)
    and written."""
    from weasyprint import HTML

    with _pdf_lock:
        fetcher, css, fonts = _pdf_resources(base_dir)
        pdf = HTML(string=html, base_url=str(base_dir), url_fetcher=fetcher).write_pdf(
            stylesheets=[css], font_config=fonts)
    assert pdf is not None
    return bytes(pdf)


def _pdf_job(html: str, base_dir: str, freeze: bool) -> bytes:
    """:func:`html_to_pdf` (run by a report worker); ``freeze``: the warm-up's, after
    which the worker's heap is frozen."""
    pdf = html_to_pdf(html, base_dir=Path(base_dir))
    if freeze:
        pdf_pool.freeze_heap()
    return pdf


#: Hip A of the spec (§9) with a necrosis: the warm-up draws all four pictures.
_WARM_UP_HIP: dict[str, Any] = {
    "l_mm": 199.1, "c_mm": 60.9, "h_mm": 143.1, "z_mm": 60.6, "x_mm": 17.4, "r_mm": 22.5,
    "ce_deg": 32.0, "weight_kg": 70.0,
    "necrosis": {"theta_deg": 4.0, "phi_deg": 180.0, "size_deg": 28.0},
}


def warm_up(base_dir: Path, env: Environment | None = None) -> None:
    """Load WeasyPrint, its fonts and the plotting code once, so that the first report
    a clinician asks for is not the slow one (run in a background thread at start-up).

    With ``env``, prints the whole report of a published hip (not a stored analysis: its
    pictures are drawn here and kept nowhere), superseded and with a patient, so that
    every template, font, the SVG, table and page-margin code of WeasyPrint and
    matplotlib's fonts and mathtext are loaded; else a line of text."""
    try:
        figs = _figures_module()
        if env is None or figs is None:
            pdf_pool.run(_pdf_job, "<p>HIPSTRESS <b>warm-up</b> 3582 m⁻²</p>", str(base_dir),
                         True, every_worker=True)
            return
        from datetime import UTC, datetime

        from app.schemas.inputs import HipInputs
        from app.services.compute import compute

        inputs = HipInputs(**_WARM_UP_HIP)
        results = compute(inputs)
        now = datetime.now(UTC)
        a = Analysis(id=0, kind="hip", inputs=inputs.model_inputs(), side="right",
                     results=results, model_version=str(results["model_version"]),
                     created_at=now)
        patient = Patient(identifier="WARM-UP", name="Warm Up", side="right")
        # in the report workers when there are any (app.services.pdf_pool)
        figures, _ = pdf_pool.run(_draw_job, 0, a.inputs, results, a.model_version, True,
                                  "right", every_worker=True)
        context = _context(a, patient=patient, superseded={"id": 1, "created_at": now},
                           corrects=None, figures=figures, author="warm-up")
        pdf_pool.run(_pdf_job, report_html(env, context, for_pdf=True), str(base_dir), True,
                     every_worker=True)
    except Exception:  # only an optimisation; the real request will report errors
        _log.warning("report warm-up failed", exc_info=True)
        return
    # Everything loaded so far (modules, fonts, templates) lives as long as the process:
    # out of the collector's sight, a full collection no longer walks it — one fell into
    # every second or third report, ~0.1 s each (bench/bench_pdf.py).
    gc.collect()
    gc.freeze()
