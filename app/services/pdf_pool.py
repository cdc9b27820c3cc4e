"""Report pictures and PDFs made in worker processes (``HIPSTRESS_PDF_WORKERS``, default 1).

WeasyPrint's layout and PDF writer and matplotlib's stress maps are pure Python:
≈ 0.3–0.6 s of CPU per report whose pictures are not drawn yet, all of it under the
server process's GIL. Made in the server, a report stalls every request in flight for
that time, and under load the reports queue behind one another (bench/bench_load.py: a
median wait of 30 s). Made in a worker process they use a core of their own, and the
server thread only waits (GIL released) for the result.

The workers are stateless: a job gets plain data (an analysis's inputs and results, or a
report's finished HTML) and returns SVG strings or PDF bytes; caching stays in the
server (:mod:`app.services.reports`, :mod:`app.services.figure_cache`). They are warmed up
with a whole report at start-up, so that the first clinician's report loads no fonts.
With 0 workers, or before :func:`start`, jobs run in the calling process. A worker that
dies is replaced; the job it was on then runs in the calling process.
"""

from __future__ import annotations

import gc
import logging
import multiprocessing
import multiprocessing.connection
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TypeVar

__all__ = ["start", "stop", "run", "active", "idle", "freeze_heap"]

_log = logging.getLogger(__name__)
_lock = threading.Lock()
_pool: ProcessPoolExecutor | None = None
_workers = 0
_busy = 0  # jobs submitted and not finished
_logging: tuple[str, bool] = ("INFO", True)
T = TypeVar("T")


def _init_worker(level: str, json_lines: bool) -> None:
    from app.core.logging import configure_logging

    configure_logging(level, json_lines=json_lines)  # the server's log format
    # A worker ends with its server, however the server ends (a SIGKILL included):
    # otherwise it waits for jobs forever, or writes the PDFs still queued.
    parent = multiprocessing.parent_process()
    if parent is not None:
        def orphaned() -> None:
            multiprocessing.connection.wait([parent.sentinel])
            os._exit(0)

        threading.Thread(target=orphaned, name="parent-watch", daemon=True).start()


def freeze_heap() -> None:
    """Move what is alive now out of the garbage collector's sight (after a warm-up:
    modules, fonts and the plotting state live as long as the process)."""
    gc.collect()
    gc.freeze()


def _new_pool() -> ProcessPoolExecutor:
    # Spawned, not forked: the server's threads, sockets and database connections stay
    # out of the workers.
    return ProcessPoolExecutor(max_workers=_workers,
                               mp_context=multiprocessing.get_context("spawn"),
                               initializer=_init_worker, initargs=_logging)


def start(workers: int, *, log_level: str = "INFO", log_json: bool = True) -> None:
    """Start ``workers`` worker processes (0: none, jobs run in the calling process)."""
    global _pool, _workers, _logging
    with _lock:
        if _pool is not None or workers <= 0:
            return
        _workers, _logging = workers, (log_level, log_json)
        _pool = _new_pool()


def stop() -> None:
    """Stop the workers (jobs in progress are abandoned)."""
    global _pool
    with _lock:
        pool, _pool = _pool, None
    if pool is not None:
        # queued jobs cancelled; the one under way (< 1 s) is finished, then the
        # workers exit
        pool.shutdown(wait=True, cancel_futures=True)


def active() -> bool:
    """Whether jobs go to worker processes."""
    return _pool is not None


def idle() -> bool:
    """Whether no job is under way or waiting (a prefetch starts only then, so that it
    never delays a report somebody asked for by more than one job)."""
    return _busy == 0


def run(fn: Callable[..., T], *args: Any, every_worker: bool = False) -> T:
    """``fn(*args)`` in a worker (``fn`` a module-level function, arguments and result
    picklable), or in the calling process without workers or when the worker died.
    ``every_worker``: as many times as there are workers, for the warm-up (each idle
    worker takes one as a rule, not by guarantee; the first result is returned)."""
    global _busy
    with _lock:
        _busy += 1
    try:
        return _run(fn, *args, every_worker=every_worker)
    finally:
        with _lock:
            _busy -= 1


def _run(fn: Callable[..., T], *args: Any, every_worker: bool) -> T:
    global _pool
    pool = _pool
    if pool is None:
        return fn(*args)
    try:
        jobs = [pool.submit(fn, *args) for _ in range(_workers if every_worker else 1)]
        return [job.result() for job in jobs][0]
    except BrokenProcessPool:
        _log.error("a report worker process died; starting new ones")
        with _lock:
            if _pool is pool:
                _pool = _new_pool()
        pool.shutdown(wait=False, cancel_futures=True)
        return fn(*args)
