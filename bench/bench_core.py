"""Benchmark of the scientific core (issues 2 and 14).

Prints, in one run, every figure of issue 14 for the implementations side by side, as
ratios against today's (``--old``, by default commit b8c441f: main before the compiled
kernel, whose analyse_batch is the single-pass numpy kernel with ``<U29`` reasons; it
is checked out into a temporary directory with ``git archive``) and against the path
before issue 14 (bench/_reference_core.py):
(a) force + intact-stress throughput of analyse_batch at N = 1e6 and 1e7 hips, float64
and float32, 1 and 2 threads; (b) the time of small calls (1, 10, 100 hips); (c) the
peak memory per hip (tracemalloc, and the growth of the RSS peak as a cross-check) and
the outputs it is made of; (d) numba: import, compilation on the first call and the
first call from the on-disk cache; (e) a straightforward per-hip loop that solves the
pole equation with scipy.optimize.fsolve, checked like the kernel against a converged
reference (scipy.optimize.brentq on the bracket of §3.1); (f) one ``analyse_hip``
call, with and without necrosis. Each figure is measured in a fresh process
(bench/_core_worker.py), old and new one after the other; the load average is printed
with the figures: the machine is shared.

Run: ``.venv/bin/python bench/bench_core.py [--n 1000000] [--n-large 10000000]
[--loop 10000] [--old b8c441f]``
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np
from scipy.optimize import brentq, fsolve

from hipmodel import NecroticCap, analyse_batch, analyse_hip
from hipmodel.force import resultant_force

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, HERE)
from _core_worker import population  # noqa: E402
from _reference_core import analyse_batch_reference  # noqa: E402

DEG = np.pi / 180


def _eq(th, t):  # type: ignore[no-untyped-def]
    return np.tan(th - t) - np.sin(th) ** 2 / (np.pi - th + np.sin(th) * np.cos(th))


def _p_max(R, th, t, r):  # type: ignore[no-untyped-def]
    p0 = 3 * R * np.cos(th - t) / (2 * r**2 * (np.pi - th + np.sin(th) * np.cos(th)))
    return p0 if th <= np.pi / 2 else p0 * np.sin(th)


def naive_one(l, C, H, z, x, r, ce):  # type: ignore[no-untyped-def]
    """Per-hip loop: reduction model, then the pole equation by fsolve; also the
    converged p_max by brentq on (ϑ_Ra, ϑ_Ra + π/2) (the tangent form changes sign
    once there; its pole at Θ = ϑ_Ra + π/2 is excluded by a 1e-12 margin)."""
    f = resultant_force(l, C, H, z, x, strict=False)
    R, tr = float(f.magnitude), float(f.theta_R)
    t = np.pi / 2 - ce - tr
    th = float(fsolve(_eq, t + 0.3, args=(t,))[0])
    if abs(t) < 1e-15:
        th_ref = 0.0
    else:
        th_ref = brentq(_eq, abs(t) + 1e-15, abs(t) + np.pi / 2 - 1e-12, args=(abs(t),),
                        xtol=1e-15, rtol=1e-15)
    return _p_max(R, th, t, r), _p_max(R, th_ref, abs(t), r)


def best_of(fn, repeat):  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def load() -> str:
    return "load " + " ".join(open("/proc/loadavg").read().split()[:3])


def worker(tree: str, impl: str, what: str, **kw) -> dict:  # type: ignore[no-untyped-def]
    """One figure from bench/_core_worker.py with ``tree`` on PYTHONPATH."""
    cmd = [sys.executable, os.path.join(HERE, "_core_worker.py"), impl, what]
    for k, v in kw.items():
        cmd += [f"--{k}", str(v)]
    env = {**os.environ, "PYTHONPATH": tree}
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    if res.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{res.stderr}")
    return json.loads(res.stdout)


def old_tree(rev: str, into: str) -> str:
    """hipmodel of commit ``rev`` in the directory ``into``."""
    arc = subprocess.run(["git", "-C", ROOT, "archive", rev, "hipmodel"], check=True,
                         capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", into], input=arc, check=True)
    return into


def first_call(tree: str) -> tuple[tuple[float, float], ...]:
    """Seconds (wall, CPU) to the end of the first numba call: with an empty cache
    (compilation), from the cache it wrote, and the numpy engine (the import time
    without numba)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold = _first(tree, env)
        warm = _first(tree, env)
    return cold, warm, _first(tree, {"HIPSTRESS_NUMBA": "0"})


def _first(tree: str, env: dict) -> tuple[float, float]:
    cmd = [sys.executable, os.path.join(HERE, "_core_worker.py"), "old", "first"]
    res = subprocess.run(cmd, env={**os.environ, "PYTHONPATH": tree, **env},
                         capture_output=True, text=True, check=True)
    out = json.loads(res.stdout)
    return float(out["first_s"]), float(out["first_cpu_s"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--n-large", type=int, default=10_000_000)
    ap.add_argument("--loop", type=int, default=10_000)
    ap.add_argument("--old", default="b8c441f",
                    help="commit of today's implementation (default: main before numba)")
    args = ap.parse_args()
    tmp = tempfile.TemporaryDirectory()
    old = old_tree(args.old, tmp.name)
    new = ROOT
    print(f"old = analyse_batch of {args.old} (numpy kernel); new = this tree, engines "
          f"numpy (fallback) and numba (default); ref = bench/_reference_core.py; "
          f"{load()}; {os.cpu_count()} CPUs")

    pop = population(args.n)
    ref = analyse_batch_reference(*pop)
    nb = analyse_batch(*pop, engine="numba")
    npk = analyse_batch(*pop, engine="numpy")
    same = all(np.array_equal(getattr(getattr(npk, p), f), getattr(getattr(ref, p), f),
                              equal_nan=getattr(getattr(ref, p), f).dtype.kind == "f")
               for p in ("force", "stress") for f in getattr(ref, p).__dataclass_fields__)
    rel = {}
    for p in ("force", "stress"):
        for f in getattr(npk, p).__dataclass_fields__:
            a, b = getattr(getattr(nb, p), f), getattr(getattr(npk, p), f)
            if b.dtype.kind != "f":
                continue
            scale = np.abs(b)  # as tests/hipmodel/test_jit.py: angles 1 rad, G_p p0/r
            if f in ("theta_R", "pole", "pole_theta", "pole_phi", "theta_a",
                     "functional_angle"):
                scale = np.maximum(scale, 1.0)
            elif f == "gradient_index":
                scale = np.maximum(scale, np.abs(npk.stress.p0) / pop[5])
            rel[f"{p}.{f}"] = float(np.nanmax(np.abs(a - b) / scale))
    worst = max(rel, key=rel.get)  # type: ignore[arg-type]
    print(f"N = {args.n:,} hips ({ref.valid.mean():.1%} valid): numpy engine equals the "
          f"reference bit for bit: {same}; numba engine max scaled difference "
          f"{rel[worst]:.1e} ({worst}; bound 1e-12); validity identical: "
          f"{bool(np.array_equal(nb.valid, npk.valid))}")
    del ref, nb, npk

    print("\n(a) throughput [M hips/s of wall time] (best of 3; 2 at the large N); in "
          "brackets M hips per CPU second of the process (all threads): on a loaded "
          "machine the wall figure of 2 threads is not that of 2 free cores")
    print(f"  {'N':>11} {'dtype':>7} {'thr':>3} {'ref':>12} {'old':>12} {'numpy':>12} "
          f"{'numba':>12}  numba/old numba/ref  load")

    def cell(r: dict | None) -> str:
        if r is None:
            return f"{'-':>12}"
        return f"{r['hips_per_s'] / 1e6:5.2f} ({r['hips_per_cpu_s'] / 1e6:4.2f})"

    for n in (args.n, args.n_large):
        rep = 3 if n == args.n else 2
        for dt in ("float64", "float32"):
            for w in (1, 2):
                kw = {"n": n, "workers": w, "dtype": dt, "repeat": rep}
                r_ref = (worker(new, "reference", "rate", **kw)
                         if dt == "float64" and n == args.n else None)
                r_old = worker(old, "old", "rate", **kw)
                r_np = worker(new, "numpy", "rate", **kw)
                r_nb = worker(new, "numba", "rate", **kw)
                v_ref = r_ref["hips_per_s"] if r_ref else float("nan")
                print(f"  {n:>11,} {dt:>7} {w:>3} {cell(r_ref)} {cell(r_old)} {cell(r_np)} "
                      f"{cell(r_nb)}  x{r_nb['hips_per_s'] / r_old['hips_per_s']:>7.2f} "
                      f"x{r_nb['hips_per_s'] / v_ref:>7.2f}  {load()}", flush=True)

    print("\n(b) one call of k hips [µs of wall time (of CPU time)] (best of 7 runs of "
          "~50 ms, at most 2000 calls)")
    c = {impl: worker(tree, impl, "calls") for tree, impl in
         ((new, "reference"), (old, "old"), (new, "numpy"), (new, "numba"))}
    for k in (1, 10, 100):
        v = {impl: c[impl][f"us_{k}"] for impl in c}
        u = {impl: c[impl][f"cpu_us_{k}"] for impl in c}
        print(f"  {k:>3} hip(s): " + "  ".join(
            f"{lab} {v[impl]:,.1f} ({u[impl]:,.1f})" for lab, impl in
            (("ref", "reference"), ("old", "old"), ("numpy", "numpy"), ("numba", "numba")))
            + f"  numba/old x{v['old'] / v['numba']:.1f} (x{u['old'] / u['numba']:.1f})"
            f"  [{load()}]")

    print(f"\n(c) peak memory of one call [B/hip] at N = {args.n:,}, 2 threads "
          "(tracemalloc; RSS peak growth in brackets)")
    peaks = {}
    for label, tree, impl, dt in (("ref", new, "reference", "float64"),
                                  ("old", old, "old", "float64"),
                                  ("old float32", old, "old", "float32"),
                                  ("numpy", new, "numpy", "float64"),
                                  ("numpy float32", new, "numpy", "float32"),
                                  ("numba", new, "numba", "float64"),
                                  ("numba float32", new, "numba", "float32")):
        p = peaks[label] = worker(tree, impl, "peak", n=args.n, dtype=dt)
        print(f"  {label:>14}: {p['peak_B']:6.0f} ({p['rss_B']:4.0f}), of which outputs "
              f"{p['outputs_B']:5.1f}")
    print(f"  numba/old x{peaks['old']['peak_B'] / peaks['numba']['peak_B']:.2f} "
          f"(float32 x{peaks['old float32']['peak_B'] / peaks['numba float32']['peak_B']:.2f})"
          f"; the float64 outputs: " + ", ".join(
              f"{k} {v:.0f}" for k, v in peaks["numba"]["fields"].items()))

    cold, warm, no_numba = first_call(new)
    print(f"\n(d) first call in a new process, import included [s of wall time (of CPU "
          f"time)]: numba with an empty cache {cold[0]:.2f} ({cold[1]:.2f}) (compilation), "
          f"from its cache {warm[0]:.2f} ({warm[1]:.2f}); numpy engine {no_numba[0]:.2f} "
          f"({no_numba[1]:.2f})  [{load()}]")

    sub = [p[: args.loop] for p in pop]
    kern = analyse_batch(*sub)
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pairs = np.array([naive_one(*(p[i] for p in sub)) for i in range(args.loop)])
    t_loop = time.perf_counter() - t0
    n_warn = sum("not making good progress" in str(w.message) for w in caught)
    ok = kern.valid
    conv = pairs[ok, 1]
    e_vec = np.max(np.abs(kern.stress.p_max[ok] / conv - 1))
    e_fs = np.abs(pairs[ok, 0] / conv - 1)
    n_bad = int((e_fs > 1e-6).sum())
    rate = args.n / best_of(lambda: analyse_batch(*pop), 3)[0]
    print(f"\n(e) per-hip loop with fsolve: {args.loop:,} hips {t_loop:.3f} s, "
          f"{args.loop / t_loop:,.0f} hips/s; numba kernel (2 threads, N = {args.n:,}) "
          f"x{rate / (args.loop / t_loop):,.0f}")
    print(f"  against the converged brentq reference ({int(ok.sum()):,} valid hips): "
          f"kernel max rel. error of p_max {e_vec:.1e}; fsolve max {e_fs.max():.1e}, "
          f"misconverged (> 1e-6) on {n_bad} hip(s)"
          + (f" (1 in {ok.sum() / n_bad:,.0f})" if n_bad else "")
          + f", {n_warn} 'not making good progress' warning(s)")

    hip = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, 32 * DEG)
    cap = NecroticCap(4 * DEG, np.pi, 28 * DEG)
    for label, kw in (("", {}), (" with weight", {"body_mass": 70.0}),
                      (" with necrosis", {"body_mass": 70.0, "cap": cap})):
        reps = 2000 if "necrosis" not in label else 200
        analyse_hip(*hip, **kw)
        t0 = time.perf_counter()
        for _ in range(reps):
            analyse_hip(*hip, **kw)
        dt = (time.perf_counter() - t0) / reps
        print(f"(f) single-hip analyse_hip{label}: {dt * 1e6:,.1f} µs")


if __name__ == "__main__":
    main()
