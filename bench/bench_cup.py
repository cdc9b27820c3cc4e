"""Benchmark of the cap solver shared by the necrosis and the physiognomic cup (issue 11).

Prints, side by side in one run, the time per solve of ``hipmodel.necrosis.cap_pole``
(today: the closed form with a short Newton budget, then a quadrature of the cap alone
decides a crossing) and of the previous path (the closed form with the full Newton budget,
then a 180 × 360 quadrature of the whole hemisphere), rebuilt here from the helpers both
use; the two must agree on every case (pole and reason). Cases: hip A with its necrosis,
a large cap about the acetabular axis, a cap across the border (refused), the default cup
hole over the synthetic walking cycle (normal orientation), and a 25° hole across the
loaded border (dysplastic orientation, refused). The load average is printed: the machine
is shared.

Run: ``.venv/bin/python bench/bench_cup.py [--repeat 3]``
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from hipmodel.activity import DYSPLASTIC_BETA, GAMMA, NORMAL_BETA, synthetic_walking
from hipmodel.cup import DEFAULT_HOLE, CupHole, hole_centre
from hipmodel.geometry import acetabular_frame
from hipmodel.necrosis import (
    _EPS,
    _ROUGH_MARGIN,
    _angle,
    _quadrature_pole,
    _solve_direction,
    cap_direction,
    cap_load,
    cap_pole,
)
from hipmodel.stress import (
    contact_stress,
    frontal_force,
    hemisphere_load,
    measured_force_stress,
    pelvic_to_acetabular,
)

DEG = np.pi / 180


def previous_cap_pole(d, c, cap_radius, start):
    """cap_pole before this change: full Newton budget, then the hemisphere quadrature."""
    M = cap_load(c, cap_radius)

    def load(P):
        return hemisphere_load(P) - M @ P

    def crosses(P):
        return _angle(c, P) + cap_radius > np.pi / 2 + _EPS

    P_a = _solve_direction(load, d, start)
    if P_a is None or crosses(P_a):
        rough = _quadrature_pole(d, c, cap_radius, start, 180, 360)[0]
        if rough is not None:
            if _angle(c, rough) + cap_radius > np.pi / 2 + _ROUGH_MARGIN:
                return None, "cap_crosses_medial_border"
            P_b = _solve_direction(load, d, rough)
            if P_b is not None and (P_a is None or not crosses(P_b)):
                P_a = P_b
    if P_a is None:
        return None, "no_solution"
    if crosses(P_a):
        return None, "cap_crosses_medial_border"
    return P_a, None


def _necrosis_case(theta_n, phi_n, size):
    R = frontal_force(2.78, 7.29 * DEG)
    ce = 32 * DEG
    frame = acetabular_frame(ce)
    d = frame @ (-R / np.linalg.norm(R))
    c = cap_direction(theta_n * DEG, phi_n * DEG, ce)
    start = frame @ contact_stress(R, ce, 0.0225).pole
    return [(d, c, size * DEG, start)]


def _cup_case(hole, beta, samples):
    t, F = synthetic_walking()
    F = F[samples] / 100
    load = pelvic_to_acetabular(-F, beta, GAMMA)
    d = load / np.linalg.norm(load, axis=-1, keepdims=True)
    ac = measured_force_stress(F, beta, GAMMA, 0.027)
    start = np.stack([np.sin(ac.theta_a) * np.cos(ac.phi_a),
                      np.sin(ac.theta_a) * np.sin(ac.phi_a), np.cos(ac.theta_a)], -1)
    c = hole_centre(hole, beta, GAMMA)
    return [(d[i], c, hole.size, start[i]) for i in range(len(F))]


def _time(fn, cases, repeat):
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = [fn(*a) for a in cases]
        best = min(best, time.perf_counter() - t0)
    return best / len(cases), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} "
          f"(2 shared cores); best of {args.repeat}")
    cases = {
        "necrosis hip A (4°, 180°, 28°)": _necrosis_case(4, 180, 28),
        "necrosis large cap about the axis": _necrosis_case(60, 0, 40),
        "necrosis cap across the border": _necrosis_case(70, 0, 40),
        "cup default hole, walking (101)": _cup_case(DEFAULT_HOLE, NORMAL_BETA,
                                                     slice(None)),
        "cup 25° hole across the border (5)": _cup_case(CupHole(25 * DEG, 40 * DEG, 0.0),
                                                        DYSPLASTIC_BETA, slice(0, 5)),
    }
    print(f"{'case':<38} {'previous [ms]':>14} {'today [ms]':>11} {'ratio':>7}  agree")
    for name, cs in cases.items():
        t_old, r_old = _time(previous_cap_pole, cs, args.repeat)
        t_new, r_new = _time(cap_pole, cs, args.repeat)
        agree = all(
            (a[1] == b[1]) and (a[0] is None or float(np.linalg.norm(a[0] - b[0])) < 1e-9)
            for a, b in zip(r_old, r_new, strict=True))
        print(f"{name:<38} {1e3 * t_old:>14.2f} {1e3 * t_new:>11.2f} "
              f"{t_old / t_new:>6.1f}×  {agree}")


if __name__ == "__main__":
    main()
