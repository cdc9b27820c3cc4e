"""A HIPSTRESS server with measuring instruments, for bench/bench_api.py only.

Started as ``python bench/_probe.py PORT OUT.json [--profile]`` with ``PYTHONPATH`` set to
the tree under test (this branch or the baseline), it runs the application as
``hipstress serve`` does (one uvicorn worker, same options) and, at shutdown (SIGINT),
writes what it saw to ``OUT.json``:

- ``gc``: collections per generation, their total and longest pause [ms CPU];
- ``loop``: event-loop lag: a task sleeping 2 ms measures how late it wakes (anything
  that blocks the loop: GC, a WAL checkpoint in a commit, inline database work);
- ``commit``: database COMMITs (count, total, longest, how many took > 5 ms: a SQLite
  commit that runs a WAL checkpoint fsyncs the database file);
- ``write_lock``: time SQLite writers waited for the process's write lock;
- ``ping``: PostgreSQL pool pre-pings; ``threads``: hand-offs to the thread pool;
- with ``--profile``: cProfile (thread CPU time) of the event loop thread and of every
  worker thread, reduced to the inclusive time of the phases of a request
  (bench_api.PHASES); with ``PROBE_PSTATS=FILE`` in the environment also the
  whole profile as a pstats file.

Nothing here is imported by the application.
"""

from __future__ import annotations

import asyncio
import cProfile
import gc
import json
import os
import pstats
import signal
import sys
import threading
import time
from typing import Any

_stats: dict[str, Any] = {
    "gc": {str(g): {"n": 0, "ms": 0.0, "max_ms": 0.0} for g in range(3)},
    "loop": {"samples": 0, "max_lag_ms": 0.0, "lag_over_5ms": 0, "lag_ms_total": 0.0},
    "commit": {"n": 0, "ms": 0.0, "max_ms": 0.0, "over_5ms": 0},
    "write_lock": {"n": 0, "ms": 0.0, "max_ms": 0.0},
    "ping": {"n": 0, "ms": 0.0},
    "threads": {"n": 0},
}
_gc_t0 = [0.0]
_profilers: list[cProfile.Profile] = []
_profiling = [False]
_snapshot: list[dict[str, Any]] = []
_local = threading.local()


def _gc_cb(phase: str, info: dict[str, Any]) -> None:
    if not _stats.get("window"):
        return
    # CPU time: on a loaded machine the wall time of a collection is mostly preemption.
    if phase == "start":
        _gc_t0[0] = time.thread_time()
        return
    ms = (time.thread_time() - _gc_t0[0]) * 1e3
    g = _stats["gc"][str(info["generation"])]
    g["n"] += 1
    g["ms"] += ms
    g["max_ms"] = max(g["max_ms"], ms)


def _timed(target: Any, name: str, key: str, slow_ms: float | None = None) -> None:
    orig = getattr(target, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return orig(*args, **kwargs)
        finally:
            ms = (time.perf_counter() - t0) * 1e3
            s = _stats[key]
            s["n"] += 1
            s["ms"] += ms
            if "max_ms" in s:
                s["max_ms"] = max(s["max_ms"], ms)
            if slow_ms is not None and ms > slow_ms:
                s["over_5ms"] += 1

    setattr(target, name, wrapper)


def _install(profile: bool) -> None:
    gc.callbacks.append(_gc_cb)
    _stats["window"] = False
    from sqlalchemy.engine.default import DefaultDialect

    _timed(DefaultDialect, "do_commit", "commit", slow_ms=5.0)
    _timed(DefaultDialect, "_do_ping_w_event", "ping")  # pool pre-ping, every dialect
    import app.core.db as db

    _timed(db._SerialWriteSession, "_take", "write_lock")
    import anyio.to_thread

    orig_run_sync = anyio.to_thread.run_sync

    async def run_sync(func: Any, *args: Any, **kwargs: Any) -> Any:
        _stats["threads"]["n"] += 1
        if not profile:
            return await orig_run_sync(func, *args, **kwargs)

        if not _profiling[0]:
            return await orig_run_sync(func, *args, **kwargs)

        def in_thread(*a: Any) -> Any:
            p = getattr(_local, "profiler", None)
            if p is None:
                p = _local.profiler = cProfile.Profile(time.thread_time)
                _profilers.append(p)
            p.enable()
            try:
                return _work(func, *a)  # profiled as a whole: the thread's share
            finally:
                p.disable()

        return await orig_run_sync(in_thread, *args, **kwargs)

    anyio.to_thread.run_sync = run_sync  # type: ignore[assignment]


def _work(func: Any, *args: Any) -> Any:
    return func(*args)


async def _lag_monitor() -> None:
    s = _stats["loop"]
    while True:
        t0 = time.perf_counter()
        await asyncio.sleep(0.002)
        lag = (time.perf_counter() - t0 - 0.002) * 1e3
        s["samples"] += 1
        s["max_lag_ms"] = max(s["max_lag_ms"], lag)
        if lag > 5:
            s["lag_over_5ms"] += 1
            s["lag_ms_total"] += lag


def main() -> None:
    port, out = int(sys.argv[1]), sys.argv[2]
    profile = "--profile" in sys.argv
    import uvicorn

    from app.core.config import get_settings
    from app.core.db import Database
    from app.services.users import ensure_admin

    db = Database(get_settings().database_url)
    with db.session() as s:  # as `hipstress serve` does before it starts uvicorn
        ensure_admin(s, get_settings().admin_password)
    db.dispose()
    _install(profile)
    from app.main import app as application

    # CPU time of the thread, not wall time: waits (network, locks, other processes
    # on these cores) are not the request's CPU.
    main_profiler = cProfile.Profile(time.thread_time)
    if profile:
        _profilers.append(main_profiler)

    def toggle(signum: int, _frame: Any) -> None:
        # SIGUSR1 starts the measured window, SIGUSR2 ends it (start-up, warm-up and
        # shutdown stay out of the figures).
        on = signum == signal.SIGUSR1
        if on:
            for key in ("gc", "loop", "commit", "write_lock", "ping", "threads"):
                _reset(_stats[key])
        _profiling[0] = on and profile
        if profile:
            (main_profiler.enable if on else main_profiler.disable)()
        _stats["window"] = on
        if not on:
            _snapshot[:] = [json.loads(json.dumps(_stats))]

    signal.signal(signal.SIGUSR1, toggle)
    signal.signal(signal.SIGUSR2, toggle)
    monitor: list[asyncio.Task[None]] = []

    async def app(scope: Any, receive: Any, send: Any) -> None:
        if not monitor:
            monitor.append(asyncio.get_running_loop().create_task(_lag_monitor()))
        await application(scope, receive, send)

    try:
        uvicorn.run(app, host="127.0.0.1", port=port, access_log=False,
                    log_config=None, proxy_headers=False)
    finally:
        main_profiler.disable()
        result = _snapshot[0] if _snapshot else dict(_stats)
        if profile:
            st = pstats.Stats(_profilers[0])
            for p in _profilers[1:]:
                p.create_stats()
                st.add(p)
            if os.environ.get("PROBE_PSTATS"):  # the whole profile, for pstats
                st.dump_stats(os.environ["PROBE_PSTATS"])
            result["profile"] = {f"{k[0]}:{k[2]}": [v[1], v[3], v[2]]
                                 for k, v in st.stats.items()}  # type: ignore[attr-defined]
        with open(out, "w") as f:
            json.dump(result, f)


def _reset(d: dict[str, Any]) -> None:
    for k, v in d.items():
        if isinstance(v, dict):
            _reset(v)
        else:
            d[k] = type(v)()


if __name__ == "__main__":
    main()
