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
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jinja2 import Environment
from sqlalchemy.orm import Session, object_session

from app.core.formatting import fmt_quantity
from app.models import Analysis, Patient, User
from app.services import figure_cache, pdf_pool
from app.services.exports import export_csv, export_json, flatten
from app.services.readings import current_results, summary

__all__ = [
    "ResultRow",
    "result_rows",
    "input_rows",
    "input_changes",
    "figures_for",
    "side_of",
    "report_context",
    "report_html",
    "report_pdf",
    "export_json",
    "export_csv",
    "flatten",
    "prefetch_figures",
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
    return rows


_INPUT_LABELS = [
    ("c_mm", "C", "pelvic width", "mm"),
    ("h_mm", "H", "pelvic height", "mm"),
    ("z_mm", "z", "greater trochanter, horizontal", "mm"),
    ("x_mm", "x", "greater trochanter, vertical", "mm"),
    ("l_mm", "l", "interhip distance", "mm"),
    ("r_mm", "r", "femoral head radius", "mm"),
    ("ce_deg", "ϑ_CE", "centre-edge angle", "°"),
    ("weight_kg", "m", "body mass", "kg"),
]


def input_rows(inputs: dict[str, Any]) -> list[ResultRow]:
    """The inputs as table rows (necrosis included when given)."""
    rows = [ResultRow(k, sym, lab, fmt_quantity(k, inputs.get(k)), unit)
            for k, sym, lab, unit in _INPUT_LABELS if inputs.get(k) is not None]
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


class _LRU:
    def __init__(self, size: int) -> None:
        self.size = size
        self.data: OrderedDict[Any, Any] = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key: Any) -> Any:
        with self.lock:
            if key in self.data:
                self.data.move_to_end(key)
                return self.data[key]
            return None

    def put(self, key: Any, value: Any) -> None:
        with self.lock:
            self.data[key] = value
            self.data.move_to_end(key)
            while len(self.data) > self.size:
                self.data.popitem(last=False)


_figure_cache = _LRU(128)
_pdf_cache = _LRU(64)


def _figures_module() -> Any:
    try:
        import app.figures as figures  # written by the figures work; optional until then
    except ModuleNotFoundError as exc:
        if exc.name != "app.figures":
            raise
        return None
    return figures


def _figure_key(a: Analysis, pngs: bool, side: str | None) -> str:
    # The pictures follow from the inputs and results, the model version, the drawing
    # code and the hip's side alone (app.services.figure_cache).
    return figure_cache.figure_key(a.id, a.inputs, a.results, a.model_version, side, pngs)


def side_of(session: Session | None, a: Analysis) -> str | None:
    """The examined hip (``"left"``, ``"right"``) of the analysis' patient, else None."""
    if session is None or a.patient_id is None:
        return None
    patient = session.get(Patient, a.patient_id)
    side = patient.side if patient is not None else None
    return side if side in ("left", "right") else None


# Keys being drawn now: a second request for them waits for the first drawing instead of
# drawing again (a prefetch and the report it prepares for often meet here).
_drawing: dict[str, threading.Event] = {}
_drawing_lock = threading.Lock()


def figures_for(a: Analysis, *, pngs: bool = False, side: str | None = None) -> dict[str, Any]:
    """Frontal-plane drawings (inline SVG; intact and, with necrosis, necrotic) and, with
    ``pngs``, the top and frontal stress maps as SVG ``data:`` URIs (``map_top``,
    ``map_frontal``: vector graphics with real text, so the PDF keeps it). ``side`` is the
    patient's hip: a left hip is drawn mirrored, None in the right-hip convention with a
    note. Missing pieces are ``None`` (the page says so) rather than an error.

    Drawn once per analysis and side: kept in memory and, when the app configured one,
    in the disk cache of :mod:`app.services.figure_cache` (which survives restarts)."""
    key = _figure_key(a, pngs, side)
    while True:
        cached = _figure_cache.get(key)
        if cached is not None:
            return dict(cached)
        disk = figure_cache.active()
        stored = disk.get(key) if disk is not None else None
        if stored is not None:
            _figure_cache.put(key, stored)
            return dict(stored)
        with _drawing_lock:
            busy = _drawing.get(key)
            if busy is None:
                done = _drawing[key] = threading.Event()
        if busy is None:
            break
        busy.wait(60)  # then look again (a failed drawing leaves nothing: draw here)
        if not busy.is_set():
            return _draw_here_or_in_worker(a, pngs, side)[0]
    try:
        out, complete = _draw_here_or_in_worker(a, pngs, side)
        if complete:
            _figure_cache.put(key, dict(out))
            if disk is not None:
                disk.put(key, out)
        return out
    finally:
        with _drawing_lock:
            _drawing.pop(key, None)
        done.set()


def _draw_here_or_in_worker(a: Analysis, pngs: bool, side: str | None
                            ) -> tuple[dict[str, Any], bool]:
    """The stress maps (matplotlib, ≈ 0.1 s each) in a report worker when there is one
    (:mod:`app.services.pdf_pool`); the frontal drawings alone, for the result page,
    here: a few milliseconds, not worth waiting behind a report in the worker's queue."""
    if not pngs:
        return _draw(a, pngs, side)
    return pdf_pool.run(_draw_job, a.id, dict(a.inputs), dict(a.results),
                        a.model_version, pngs, side)


def _draw_job(analysis_id: int | None, inputs: dict[str, Any], results: dict[str, Any],
              model_version: str, pngs: bool, side: str | None
              ) -> tuple[dict[str, Any], bool]:
    """:func:`_draw` from plain data (run by a report worker)."""
    a = Analysis(id=analysis_id, inputs=inputs, results=results, model_version=model_version)
    return _draw(a, pngs, side)


def _draw(a: Analysis, pngs: bool, side: str | None) -> tuple[dict[str, Any], bool]:
    """The pictures, and whether all of them could be drawn (only then are they kept)."""
    out: dict[str, Any] = {"svg": None, "svg_necrosis": None, "map_top": None,
                           "map_frontal": None}
    figs = _figures_module()
    if figs is None:
        return out, False
    nec = a.results.get("necrosis_stress") or {}
    with_nec = bool(nec.get("valid"))
    try:
        out["svg"] = figs.frontal_section_svg(a.inputs, a.results, with_necrosis=False,
                                              side=side)
        if with_nec:
            out["svg_necrosis"] = figs.frontal_section_svg(a.inputs, a.results,
                                                           with_necrosis=True, side=side)
        if pngs:
            for view in ("top", "frontal"):
                svg = figs.stress_map_svg(a.inputs, a.results, view=view,
                                          with_necrosis=with_nec, side=side)
                out[f"map_{view}"] = figs.svg_data_uri(svg)
    except Exception:  # a broken figure must not hide the numbers
        _log.exception("figure rendering failed", extra={"analysis_id": a.id})
        return out, False
    return out, True


_prefetcher = ThreadPoolExecutor(max_workers=1, thread_name_prefix="figure-prefetch")
_pending: set[int] = set()
_pending_lock = threading.Lock()


def prefetch_figures(a: Analysis) -> bool:
    """Render the stress-map pictures of ``a`` in the background, so that its report and
    PDF, likely asked for next, come quickly. At most two analyses wait; beyond that the
    call does nothing (returns False), so a burst of views cannot pile up work."""
    side = side_of(object_session(a), a)
    if a.id is None or _figure_cache.get(_figure_key(a, True, side)) is not None:
        return False
    with _pending_lock:
        if a.id in _pending or len(_pending) >= 2:
            return False
        _pending.add(a.id)
    # A detached copy: the request's session may be closed while the picture is drawn.
    copy = Analysis(id=a.id, inputs=dict(a.inputs), results=dict(a.results),
                    model_version=a.model_version)

    def run() -> None:
        try:
            figures_for(copy, pngs=True, side=side)
        finally:
            with _pending_lock:
                _pending.discard(copy.id)

    _prefetcher.submit(run)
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
                    "changes": input_changes(prev.inputs, a.inputs) if prev else []}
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
        "inputs": input_rows(a.inputs),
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


def report_pdf(env: Environment, session: Session, a: Analysis, user: User, *,
               base_dir: Path) -> bytes:
    """The report as a PDF (WeasyPrint), cached per analysis.

    ``base_dir`` is the directory holding ``static/``: WeasyPrint reads the stylesheet
    from disk instead of requesting it from this server.
    """
    # Per database and record (tests run several databases in one process), per
    # successor (a correction must show on the old report at once) and per version of
    # the patient record (a FHIR import may fill in a missing field).
    bind = session.get_bind()
    patient = session.get(Patient, a.patient_id) if a.patient_id is not None else None
    key = (str(bind.engine.url), a.id, user.may_see_patients, a.superseded_by,
           patient.updated_at if patient is not None else None)
    cached = _pdf_cache.get(key)
    if cached is not None:
        return bytes(cached)
    html = report_html(env, report_context(session, a, user), for_pdf=True)
    pdf = pdf_pool.run(_pdf_job, html, str(base_dir), False)
    _pdf_cache.put(key, pdf)
    return bytes(pdf)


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
        a = Analysis(id=0, kind="hip", inputs=inputs.model_dump(mode="json"),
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
