"""PDF reports written in worker processes (``HIPSTRESS_PDF_WORKERS``, default 1).

WeasyPrint's layout and PDF writer are pure Python: ≈ 0.3–0.6 s of CPU per report, all of
it under the server process's GIL. Written in the server, a report stalls every request
in flight for that time, and under load the reports queue behind one another
(bench/bench_load.py: a p99 of many seconds). Written in a worker process they use a core
of their own and the server thread only waits (GIL released) for the bytes.

The worker gets the report's finished HTML (the pictures are drawn, and cached, by the
server: :mod:`app.services.reports`) and returns the PDF; it is warmed up with a whole
report at start-up, so that the first clinician's report does not load fonts. With 0
workers, or before :func:`start`, PDFs are written in the calling process. A worker that
dies is replaced; the report it was writing is then written in the calling process.
"""

from __future__ import annotations

import gc
import logging
import multiprocessing
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

__all__ = ["start", "stop", "write_pdf", "active"]

_log = logging.getLogger(__name__)
_lock = threading.Lock()
_pool: ProcessPoolExecutor | None = None
_workers = 0


def _in_worker(html: str, base_dir: str, freeze: bool) -> bytes:
    """Runs in a worker: ``html`` → PDF bytes (``freeze``: the warm-up job, after which
    the worker's heap is moved out of the garbage collector's sight)."""
    from app.services.reports import html_to_pdf

    pdf = html_to_pdf(html, base_dir=Path(base_dir))
    if freeze:
        gc.collect()
        gc.freeze()
    return pdf


def start(workers: int) -> None:
    """Start ``workers`` worker processes (0: none, PDFs in the calling process).

    Spawned, not forked: the server's threads, sockets and database connections stay
    out of the workers."""
    global _pool, _workers
    with _lock:
        if _pool is not None or workers <= 0:
            return
        _workers = workers
        _pool = ProcessPoolExecutor(max_workers=workers,
                                    mp_context=multiprocessing.get_context("spawn"))


def stop() -> None:
    """Stop the workers (reports in progress are abandoned)."""
    global _pool
    with _lock:
        pool, _pool = _pool, None
    if pool is not None:
        pool.shutdown(wait=False, cancel_futures=True)


def active() -> bool:
    """Whether PDFs go to worker processes."""
    return _pool is not None


def write_pdf(html: str, base_dir: Path, in_process: Callable[[str, Path], bytes], *,
              warm_up: bool = False) -> bytes:
    """``html`` as PDF, written by a worker if :func:`start` started any, else (or when
    the worker died) by ``in_process(html, base_dir)``. ``warm_up``: the start-up
    report, sent to every worker."""
    global _pool
    pool = _pool
    if pool is None:
        return in_process(html, base_dir)
    try:
        jobs = [pool.submit(_in_worker, html, str(base_dir), warm_up)
                for _ in range(_workers if warm_up else 1)]
        return [job.result() for job in jobs][0]
    except BrokenProcessPool:
        _log.error("a PDF worker process died; starting new ones")
        with _lock:
            if _pool is pool:
                _pool = ProcessPoolExecutor(max_workers=_workers,
                                            mp_context=multiprocessing.get_context("spawn"))
        pool.shutdown(wait=False, cancel_futures=True)
        return in_process(html, base_dir)
