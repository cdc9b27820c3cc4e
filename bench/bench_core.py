"""Benchmark of the scientific core (issue 2).

Prints (a) vectorised force + intact-stress throughput for N = 10⁶ hips, (b) the same
computation as a straightforward per-hip loop that solves the pole equation with
scipy.optimize.fsolve (timed on a subset and extrapolated), their ratio, and (c) the
in-process time of one ``analyse_hip`` call (force, stress, reading), with and without
necrosis.

Run: ``.venv/bin/python bench/bench_core.py [--n 1000000] [--loop 2000]``
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import fsolve

from hipmodel import NecroticCap, analyse_batch, analyse_hip
from hipmodel.force import resultant_force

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


def naive_one(l, C, H, z, x, r, ce):  # type: ignore[no-untyped-def]
    """Per-hip reference: reduction model, then the pole equation by fsolve."""
    f = resultant_force(l, C, H, z, x, strict=False)
    R, tr = float(f.magnitude), float(f.theta_R)
    t = np.pi / 2 - ce - tr

    def eq(th):  # type: ignore[no-untyped-def]
        return np.tan(th - t) - np.sin(th) ** 2 / (np.pi - th + np.sin(th) * np.cos(th))

    th = float(fsolve(eq, t + 0.3)[0])
    p0 = 3 * R * np.cos(th - t) / (2 * r**2 * (np.pi - th + np.sin(th) * np.cos(th)))
    return p0 if th <= np.pi / 2 else p0 * np.sin(th)


def best_of(fn, repeat):  # type: ignore[no-untyped-def]
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--loop", type=int, default=2000)
    args = ap.parse_args()

    pop = population(args.n)
    t_vec, res = best_of(lambda: analyse_batch(*pop), 3)
    rate = args.n / t_vec
    print(f"vectorised force+stress: N = {args.n:,}  {t_vec:.3f} s  {rate:,.0f} hips/s  "
          f"({res.valid.mean():.1%} valid)")

    sub = [p[: args.loop] for p in pop]
    t0 = time.perf_counter()
    naive = np.array([naive_one(*(p[i] for p in sub)) for i in range(args.loop)])
    t_loop = time.perf_counter() - t0
    loop_rate = args.loop / t_loop
    ok = res.valid[: args.loop]
    err = np.max(np.abs(naive[ok] / res.stress.p_max[: args.loop][ok] - 1))
    print(f"per-hip loop with fsolve: {args.loop:,} hips  {t_loop:.3f} s  "
          f"{loop_rate:,.0f} hips/s  (max rel. difference of p_max {err:.1e})")
    print(f"speed-up vectorised / loop: {rate / loop_rate:,.0f}x")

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
