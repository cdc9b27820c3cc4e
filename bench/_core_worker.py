"""One measurement of bench_core.py in a process of its own (so that an older hipmodel
can be imported from a checkout of its commit, and each peak of memory starts clean).
Prints one JSON object.

Run by bench_core.py as ``python bench/_core_worker.py IMPL WHAT [options]`` with
PYTHONPATH set to the tree to measure; IMPL is ``old`` (analyse_batch of that tree as
it is), ``reference`` (bench/_reference_core.py, the path before issue 14), ``numpy``
or ``numba`` (the engines of this tree).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
import tracemalloc

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

DEG = np.pi / 180


def population(n: int, seed: int = 0) -> list[np.ndarray]:
    """Random but physiological radiograph parameters [m, rad] (as bench_core)."""
    rng = np.random.default_rng(seed)
    return [
        rng.uniform(0.16, 0.22, n),  # l
        rng.uniform(0.045, 0.075, n),  # C
        rng.uniform(0.12, 0.16, n),  # H
        rng.uniform(0.05, 0.08, n),  # z
        rng.uniform(0.01, 0.03, n),  # x
        rng.uniform(0.02, 0.03, n),  # r
        rng.uniform(5, 45, n) * DEG,  # ϑCE
    ]


def batch_fn(impl: str):  # type: ignore[no-untyped-def]
    if impl == "reference":
        from _reference_core import analyse_batch_reference

        def ref(*a, dtype=np.float64, **kw):  # type: ignore[no-untyped-def]
            if np.dtype(dtype) != np.float64:
                raise SystemExit("the reference has no float32")
            return analyse_batch_reference(*a, **kw)
        return ref
    from hipmodel import analyse_batch
    if impl == "old":
        return analyse_batch
    return lambda *a, **kw: analyse_batch(*a, engine=impl, **kw)


def _status(key: str) -> int:
    for line in open("/proc/self/status"):
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024
    raise KeyError(key)


def _reset_rss_peak() -> int:
    """Reset the RSS high-water mark to the current RSS (Linux: clear_refs 5) and return
    it [B]; where that is not possible, the peak so far (ru_maxrss)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return _status("VmRSS")
    except OSError:
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _rss_peak() -> int:
    try:
        return _status("VmHWM")
    except (OSError, KeyError):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("impl", choices=("old", "reference", "numpy", "numba"))
    ap.add_argument("what", choices=("rate", "calls", "peak", "first"))
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dtype", default="float64")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    t0 = time.perf_counter()
    fn = batch_fn(args.impl)
    dt = np.dtype(args.dtype)
    out: dict = {}
    if args.what == "first":  # import and first call (compilation, or the cache)
        fn(*population(1), dtype=dt)
        out["first_s"] = time.perf_counter() - t0
        out["first_cpu_s"] = time.process_time()  # since the process started
        out["numba_loaded"] = "numba" in sys.modules
    elif args.what == "rate":
        pop = population(args.n)
        fn(*[p[:1000] for p in pop], dtype=dt, workers=args.workers)  # warm
        best = cpu = np.inf
        for _ in range(args.repeat):
            t, c = time.perf_counter(), time.process_time()
            fn(*pop, dtype=dt, workers=args.workers)
            best = min(best, time.perf_counter() - t)
            cpu = min(cpu, time.process_time() - c)
        # Hips per second of wall time, and per CPU second of all the process's threads
        # (what a loaded machine takes from the first but not from the second).
        out["hips_per_s"] = args.n / best
        out["hips_per_cpu_s"] = args.n / cpu
    elif args.what == "calls":
        pop = population(100)
        for k in (1, 10, 100):
            sub = [p[:k] for p in pop]
            t = time.perf_counter()
            fn(*sub, dtype=dt)
            reps = max(20, min(2000, int(0.05 / (time.perf_counter() - t))))  # ~50 ms
            best = cpu = np.inf
            for _ in range(7):
                t, c = time.perf_counter(), time.thread_time()
                for _ in range(reps):
                    fn(*sub, dtype=dt)
                best = min(best, (time.perf_counter() - t) / reps)
                cpu = min(cpu, (time.thread_time() - c) / reps)
            out[f"us_{k}"] = best * 1e6
            out[f"cpu_us_{k}"] = cpu * 1e6
    else:  # peak memory per hip: tracemalloc (numpy reports to it) and the RSS peak
        pop = population(args.n)
        fn(*[p[:1000] for p in pop], dtype=dt, workers=args.workers)  # warm
        rss0 = _reset_rss_peak()
        tracemalloc.start()
        res = fn(*pop, dtype=dt, workers=args.workers)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        rss1 = _rss_peak()
        fields = {}
        for part in ("force", "stress"):
            obj = getattr(res, part)
            for f in obj.__dataclass_fields__:
                fields[f"{part}.{f}"] = getattr(obj, f).nbytes / args.n
        fields["valid"] = res.valid.nbytes / args.n
        out.update(peak_B=peak / args.n, rss_B=(rss1 - rss0) / args.n,
                   outputs_B=sum(fields.values()), fields=fields)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
