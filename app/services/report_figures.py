"""The pictures of a stored analysis: frontal-plane drawings and stress maps, drawn once
(in a report worker when there is one, :mod:`app.services.pdf_pool`) and kept in memory
and in the disk cache of :mod:`app.services.figure_cache`, which survives restarts; and
the background thread that draws them ahead of the report (:func:`prefetch_figures`).

Part of :mod:`app.services.reports`, which re-exports what others use.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from sqlalchemy.orm import Session, object_session

from app.models import Analysis
from app.services import figure_cache, pdf_pool

__all__ = ["figures_for", "side_of", "prefetch_figures"]

_log = logging.getLogger("hipstress.reports")
T = TypeVar("T")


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
    """The analysed hip (``"left"``, ``"right"``) of the analysis, else None (not
    recorded). Stored on the analysis since migration 0010, so that both hips of one
    patient can be analysed; ``session`` is kept for the callers and unused."""
    side = a.side
    return side if side in ("left", "right") else None


class _OneAtATime:
    """Keys being made now: a second request for one waits for the first to finish, then
    looks in the cache again, instead of making the same thing twice (a prefetch and the
    click it prepares for often meet here)."""

    def __init__(self) -> None:
        self._events: dict[Any, threading.Event] = {}
        self._lock = threading.Lock()

    def get(self, key: Any, lookup: Callable[[], T | None], make: Callable[[], T],
            timeout: float = 60.0) -> T:
        """``lookup()`` if it finds something, else ``make()`` (which stores what it made
        where ``lookup`` finds it), made by one caller at a time per ``key``; a caller
        that waited ``timeout`` seconds in vain makes it itself."""
        while True:
            found = lookup()
            if found is not None:
                return found
            with self._lock:
                busy = self._events.get(key)
                if busy is None:
                    done = self._events[key] = threading.Event()
            if busy is None:
                break
            if not busy.wait(timeout):
                return make()
        try:
            return make()
        finally:
            with self._lock:
                self._events.pop(key, None)
            done.set()


_drawing = _OneAtATime()


def figures_for(a: Analysis, *, pngs: bool = False, side: str | None = None) -> dict[str, Any]:
    """Frontal-plane drawings (inline SVG; intact and, with necrosis, necrotic) and, with
    ``pngs``, the top and frontal stress maps as SVG ``data:`` URIs (``map_top``,
    ``map_frontal``: vector graphics with real text, so the PDF keeps it). ``side`` is the
    patient's hip: a left hip is drawn mirrored, None in the right-hip convention with a
    note. Missing pieces are ``None`` (the page says so) rather than an error.

    Drawn once per analysis and side: kept in memory and, when the app configured one,
    in the disk cache of :mod:`app.services.figure_cache` (which survives restarts)."""
    key = _figure_key(a, pngs, side)
    disk = figure_cache.active()

    def lookup() -> dict[str, Any] | None:
        cached = _figure_cache.get(key)
        if cached is not None:
            return dict(cached)
        stored = disk.get(key) if disk is not None else None
        if stored is not None:
            _figure_cache.put(key, stored)
            return dict(stored)
        return None

    def make() -> dict[str, Any]:
        out, complete = _draw_here_or_in_worker(a, pngs, side)
        if complete:  # a failed drawing leaves nothing: the next request tries again
            _figure_cache.put(key, dict(out))
            if disk is not None:
                disk.put(key, out)
        return out

    return _drawing.get(key, lookup, make)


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
    if (a.results.get("stress") or {}).get("valid", True) is False:
        # The stress model cannot describe the hip: no stress to draw (the page says
        # why), and nothing that failed.
        out["none"] = str(a.results["stress"].get("message") or "")
        return out, True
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


#: The one thread of the background work of the result page (pictures, then the PDF:
#: :func:`app.services.reports.prefetch_report`), in the order it was queued.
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
                    model_version=a.model_version, side=a.side)

    def run() -> None:
        try:
            figures_for(copy, pngs=True, side=side)
        finally:
            with _pending_lock:
                _pending.discard(copy.id)

    _prefetcher.submit(run)
    return True


