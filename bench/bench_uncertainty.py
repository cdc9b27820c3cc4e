"""Benchmark of the uncertainty propagation (issue 22): is it cheap enough to be on by
default on the result page?

Prints, in one run, the time of one ``hipmodel.uncertainty.propagate`` of hip A (70 kg,
default uncertainties: 4000 draws for the intervals and one 4000-draw set per input for
the variance shares, 10 × 4000 hips) and of one ``analyse_hip`` of the same hip, with the
ratio; and how the 95 % interval of p_max settles with the number of draws (its end
points at 1000, 4000 and 16000 draws). The load average is printed: the machine is shared.

Run: ``.venv/bin/python bench/bench_uncertainty.py [--repeat 5]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hipmodel.analysis import analyse_hip
from hipmodel.uncertainty import INPUTS, propagate

HIP_A = (0.1991, 0.0609, 0.1431, 0.0606, 0.0174, 0.0225, float(np.radians(32.0)))


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f}, best of {args.repeat}")
    full = best(lambda: propagate(*HIP_A, body_mass=70.0), args.repeat)
    point = best(lambda: analyse_hip(*HIP_A, body_mass=70.0), args.repeat)
    print(f"propagate (intervals, probabilities, {len(INPUTS)} shares): {full * 1e3:8.1f} ms")
    print(f"analyse_hip (the point result):                  {point * 1e3:8.2f} ms")
    print(f"ratio propagate / analyse_hip: {full / point:.0f} x")
    for n in (1000, 4000, 16000):
        lo, hi = propagate(*HIP_A, body_mass=70.0, n=n).intervals["pmax_pa"]
        print(f"n = {n:5d}: 95 % interval of p_max {lo / 1e6:.3f}–{hi / 1e6:.3f} MPa")


if __name__ == "__main__":
    main()
