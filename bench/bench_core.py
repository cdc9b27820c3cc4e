"""Benchmark of the scientific core (issues 2 and 14).

Prints, side by side in one run and as ratios against today's code path
(bench/_reference_core.py, analyse_batch before the single-pass kernel):
(a) force + intact-stress throughput of analyse_batch for N hips, float64 and float32,
1 and 2 threads; (b) the time of small calls (1, 10, 100 hips); (c) the peak memory per
hip (tracemalloc); (d) a straightforward per-hip loop that solves the pole equation
with scipy.optimize.fsolve, checked like the vectorised code against a converged
reference (scipy.optimize.brentq on the bracket of §3.1: fsolve misconverges on about
1 hip in 10⁴); (e) one ``analyse_hip`` call, with and without necrosis. The load
average is printed with the figures: the machine is shared.

Run: ``.venv/bin/python bench/bench_core.py [--n 1000000] [--loop 2000]``
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc
import warnings

import numpy as np
from scipy.optimize import brentq, fsolve

from hipmodel import NecroticCap, analyse_batch, analyse_hip
from hipmodel.force import resultant_force

sys.path.insert(0, os.path.dirname(__file__))
from _reference_core import analyse_batch_reference  # noqa: E402

DEG = np.pi / 180


def population(n: int, seed: int = 0) -> list[np.ndarray]:
    """Random but physiological radiograph parameters [m, rad]."""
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


def peak_bytes(fn):  # type: ignore[no-untyped-def]
    tracemalloc.start()
    out = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    del out
    return peak


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--loop", type=int, default=2000)
    args = ap.parse_args()

    pop = population(args.n)
    ref = analyse_batch_reference(*pop)
    new = analyse_batch(*pop)
    same = all(np.array_equal(getattr(getattr(new, p), f), getattr(getattr(ref, p), f),
                              equal_nan=getattr(getattr(ref, p), f).dtype.kind == "f")
               for p in ("force", "stress") for f in getattr(ref, p).__dataclass_fields__)
    print(f"N = {args.n:,} hips ({ref.valid.mean():.1%} valid); kernel float64 equals "
          f"today's path bit for bit: {same}")
    for w in (1, 2):
        t_ref, _ = best_of(lambda w=w: analyse_batch_reference(*pop, workers=w), 3)
        t_new, _ = best_of(lambda w=w: analyse_batch(*pop, workers=w), 3)
        t_32, _ = best_of(lambda w=w: analyse_batch(*pop, workers=w, dtype=np.float32), 3)
        print(f"  {w} thread(s): today {args.n / t_ref:,.0f} hips/s, kernel float64 "
              f"{args.n / t_new:,.0f} (x{t_ref / t_new:.2f}), float32 {args.n / t_32:,.0f}"
              f" (x{t_ref / t_32:.2f})  [{load()}]")
    for k in (1, 10, 100):
        sub = [p[:k] for p in pop]
        reps = 200
        t_ref, _ = best_of(lambda sub=sub, reps=reps: [analyse_batch_reference(*sub)
                                                          for _ in range(reps)], 3)
        t_new, _ = best_of(lambda sub=sub, reps=reps: [analyse_batch(*sub) for _ in range(reps)], 3)
        print(f"  call of {k} hip(s): today {t_ref / reps * 1e6:,.0f} µs, kernel "
              f"{t_new / reps * 1e6:,.0f} µs (x{t_ref / t_new:.1f})  [{load()}]")
    b_ref = peak_bytes(lambda: analyse_batch_reference(*pop)) / args.n
    b_new = peak_bytes(lambda: analyse_batch(*pop)) / args.n
    b_32 = peak_bytes(lambda: analyse_batch(*pop, dtype=np.float32)) / args.n
    b_out = sum(getattr(getattr(new, p), f).nbytes for p in ("force", "stress")
                for f in getattr(new, p).__dataclass_fields__) / args.n
    print(f"  peak memory: today {b_ref:.0f} B/hip, kernel {b_new:.0f} (x{b_ref / b_new:.2f}),"
          f" float32 {b_32:.0f}; the float64 outputs are {b_out:.0f} B/hip, of which "
          f"{new.stress.reason.itemsize} B the {new.stress.reason.dtype} reason")
    rel32 = np.nanmax(np.abs(analyse_batch(*pop, dtype=np.float32).stress.p_max
                             / new.stress.p_max - 1))
    print(f"  float32 max rel. difference of p_max: {rel32:.1e}")

    sub = [p[: args.loop] for p in pop]
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pairs = np.array([naive_one(*(p[i] for p in sub)) for i in range(args.loop)])
    t_loop = time.perf_counter() - t0
    n_warn = sum("not making good progress" in str(w.message) for w in caught)
    ok = new.valid[: args.loop]
    conv = pairs[ok, 1]
    e_vec = np.max(np.abs(new.stress.p_max[: args.loop][ok] / conv - 1))
    e_fs = np.abs(pairs[ok, 0] / conv - 1)
    rate = args.n / best_of(lambda: analyse_batch(*pop), 1)[0]
    print(f"per-hip loop with fsolve: {args.loop:,} hips {t_loop:.3f} s, "
          f"{args.loop / t_loop:,.0f} hips/s; kernel x{rate / (args.loop / t_loop):,.0f}")
    print(f"  against the converged brentq reference: kernel max rel. error {e_vec:.1e}; "
          f"fsolve max {e_fs.max():.1e}, {int((e_fs > 1e-6).sum())} misconverged hip(s) "
          f"(> 1e-6), {n_warn} 'not making good progress' warning(s)")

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
        print(f"single-hip analyse_hip{label}: {dt * 1e6:,.1f} µs")


if __name__ == "__main__":
    main()
