"""50-digit oracles of the models, for tests only (hipmodel itself never imports mpmath).

Each function takes the *float* inputs the model gets and evaluates the specification's
formulas on their exact values at 50 significant digits, the plain way: the pole equation
of hip-models.md §3.1 in Θ_a (no rewriting in u = π − Θ_a, no series), p0, p_max, Θ, G_p
and ϑ_F of §3.2-3.3, and the 6×6 equilibrium of the reduction model (§2). 50 digits are
far more than the cancellation costs: near the rim d = π − Θ_a + sin Θ_a cos Θ_a ≈ 2u³/3
loses 3·log10(1/u) digits, 32 of them at ε = 1e-11 rad.
"""

from __future__ import annotations

from dataclasses import dataclass

import mpmath as mp

DPS = 50


@dataclass(frozen=True)
class Stress:
    """Contact stress at 50 digits (mpf); ``theta`` only for the frontal plane."""

    eps: mp.mpf  # π/2 − ϑ_Ra, the load's elevation above the plane of the rim [rad]
    theta_a: mp.mpf
    p0: mp.mpf
    p_max: mp.mpf
    gradient_index: mp.mpf
    functional_angle: mp.mpf
    theta: mp.mpf | None = None


def _g(t, tr):
    d = mp.pi - t + mp.sin(t) * mp.cos(t)
    return mp.sin(t - tr) * d - mp.sin(t) ** 2 * mp.cos(t - tr)


def pole(eps) -> mp.mpf:
    """Θ_a of §3.1 for ϑ_Ra = π/2 − eps (0 < eps ≤ π/2): bisection on the bracket
    (ϑ_Ra, ϑ_Ra + π/2), where g < 0 at the lower and > 0 at the upper end, down to a
    relative width of 1e-10 of π − Θ_a, then the Illinois method."""
    with mp.workdps(DPS):
        eps = mp.mpf(eps)
        tr = mp.pi / 2 - eps
        if tr == 0:
            return mp.mpf(0)
        lo, hi = tr, tr + mp.pi / 2
        while hi - lo > mp.mpf("1e-10") * min(mp.pi - hi, hi):
            mid = (lo + hi) / 2
            if _g(mid, tr) < 0:
                lo = mid
            else:
                hi = mid
        return mp.findroot(lambda t: _g(t, tr), (lo, hi), solver="illinois",
                           tol=mp.mpf(10) ** (-2 * DPS + 10), maxsteps=200)


def acetabular(R, eps, r) -> Stress:
    """§3.1 and §3.3 in the acetabular frame for a load of magnitude R at ε = π/2 − ϑ_Ra."""
    with mp.workdps(DPS):
        R, eps, r = mp.mpf(R), mp.mpf(eps), mp.mpf(r)
        tr = mp.pi / 2 - eps
        ta = pole(eps)
        d = mp.pi - ta + mp.sin(ta) * mp.cos(ta)
        p0 = 3 * R * mp.cos(ta - tr) / (2 * r**2 * d)
        p_max = p0 if ta <= mp.pi / 2 else p0 * mp.cos(ta - mp.pi / 2)
        return Stress(eps, ta, p0, p_max, -(p0 / r) * mp.cos(ta), mp.pi - ta)


def frontal(R: float, theta_r: float, theta_ce: float, r: float) -> Stress:
    """§3.2: ϑ_Ra = 90° − ϑCE − ϑR on the exact float inputs; Θ = ±Θ_a − 90° + ϑCE."""
    with mp.workdps(DPS):
        ce = mp.mpf(theta_ce)
        signed = mp.pi / 2 - ce - mp.mpf(theta_r)
        eps = mp.pi / 2 - abs(signed)
        s = acetabular(R, eps, r)
        side = 1 if signed >= 0 else -1
        return Stress(s.eps, s.theta_a, s.p0, s.p_max, s.gradient_index, s.functional_angle,
                      side * s.theta_a - mp.pi / 2 + ce)


def general(R_vec, theta_ce: float, r: float) -> Stress:
    """§3.2 for any model-frame force vector: −R in the acetabular frame of ϑCE (axis
    (−sin ϑCE, 0, cos ϑCE)), then §3.1; on the exact float components."""
    with mp.workdps(DPS):
        x, y, z = (mp.mpf(float(v)) for v in R_vec)
        ce = mp.mpf(theta_ce)
        norm = mp.sqrt(x * x + y * y + z * z)
        lx, ly, lz = -x / norm, -y / norm, -z / norm
        axial = -mp.sin(ce) * lx + mp.cos(ce) * lz
        e1 = -mp.cos(ce) * lx - mp.sin(ce) * lz
        transverse = mp.sqrt(e1 * e1 + ly * ly)
        eps = mp.atan2(axial, transverse)
        return acetabular(norm, eps, r)


def rel(a, b) -> float:
    """|a − b| / |b| with b at 50 digits (a float from the model)."""
    with mp.workdps(DPS):
        return float(abs(mp.mpf(float(a)) - b) / abs(b))


def reduction(l: float, C: float, H: float, z: float, x: float):
    """§2 at 50 digits on the exact float inputs [m]: the 6×6 system for
    (R_x, R_y, R_z, σ_α, σ_β, σ_γ) with W_B = 1, solved by mpmath's LU. Returns
    (R as three mpf, tensions as three mpf, the 3×3 moment matrix)."""
    from hipmodel.force import _GROUP_OF, _NINE, _TROCHANTERIC
    from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M

    with mp.workdps(DPS):
        ref = {k: mp.mpf(float(v)) for k, v in REFERENCE_PELVIS_M.items()}
        l, C, H, z, x = (mp.mpf(v) for v in (l, C, H, z, x))
        s = mp.mpf("0.24") * l / mp.mpf(float(FEMUR_LENGTH_M))
        c = mp.sqrt(1 - s * s)
        G = mp.zeros(6, 3)
        for i in range(9):
            P = [mp.mpf(float(v)) for v in _NINE.pelvic[i]]
            F = [mp.mpf(float(v)) for v in _NINE.femoral[i]]
            P = [P[0] * H / ref["H"], P[1], P[2] * C / ref["C"]]
            if _TROCHANTERIC[i]:
                F = [F[0] * x / ref["x"], F[1], F[2] * z / ref["z"]]
            F = [F[0] * c - F[2] * s, F[1], F[0] * s + F[2] * c]  # rot_y(−ϑ)
            e = [F[k] - P[k] for k in range(3)]
            n = mp.sqrt(sum(v * v for v in e))
            a = [mp.mpf(float(_NINE.pcsa[i])) * v / n for v in e]
            m = [P[1] * a[2] - P[2] * a[1], P[2] * a[0] - P[0] * a[2],
                 P[0] * a[1] - P[1] * a[0]]
            g = int(_GROUP_OF[i])
            for k in range(3):
                G[k, g] += a[k]
                G[3 + k, g] += m[k]
        wl = mp.mpf("0.16")
        b, cc = mp.mpf("0.24") * l, l / 2
        arm = (cc - wl * b) / (1 - wl)
        W = 1 - wl
        # Unknowns (R, σ): ΣF − R + W = 0 and Σ r×F + a×W = 0, a = (0, 0, arm),
        # W = (W, 0, 0): a × W = (0, arm W, 0).
        A = mp.zeros(6, 6)
        rhs = mp.zeros(6, 1)
        for k in range(3):
            A[k, k] = -1
            for g in range(3):
                A[k, 3 + g] = G[k, g]
                A[3 + k, 3 + g] = G[3 + k, g]
        rhs[0] = -W
        rhs[4] = -arm * W
        sol = mp.lu_solve(A, rhs)
        M = mp.matrix([[G[3 + k, g] for g in range(3)] for k in range(3)])
        return [sol[k] for k in range(3)], [sol[3 + g] for g in range(3)], M
