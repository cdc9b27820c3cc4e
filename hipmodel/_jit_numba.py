"""The numba functions of :mod:`hipmodel._jit` (imported by :func:`hipmodel._jit.kernel`
only, since importing numba takes ~0.6 s). Module-level functions over module-level
constants, so that numba's on-disk cache finds them again in the next process
(closures would be compiled anew each time)."""

from __future__ import annotations

import math
from typing import Any

import numba as nb
import numpy as np

from hipmodel._jit import (
    _CONST,
    _D_COEF,
    _F,
    _FIRST,
    _GROUP,
    _ORDER,
    _P,
    _PCSA,
    _TD,
    _TROCH,
    _TY,
    _UD,
    _UY,
)

__all__ = ["hips"]

# Constants as globals: numba freezes them into the compiled code.
P, F, TROCH, PCSA, GROUP, ORDER, FIRST = _P, _F, _TROCH, _PCSA, _GROUP, _ORDER, _FIRST
TY, TD, UY, UD, DC = _TY, _TD, _UY, _UD, _D_COEF
NDC = DC.size
PI = math.pi
HALF_PI = PI / 2
X0, REF_X, REF_Z, REF_H, REF_C, WL = (float(v) for v in _CONST[:6])
INV_H, INV_UH = float(_CONST[6]), float(_CONST[8])
TN, UN = int(_CONST[7]), int(_CONST[9])
EPS_SWITCH, MIN_FA, U_SERIES, PI_LO = (float(v) for v in _CONST[10:14])

def jit(f: Any) -> Any:
    """numba.njit without the GIL, fastmath off (no reassociation or contraction: the
    operations as written), division by zero as IEEE (error_model="numpy"), cached on
    disk; compiled in memory (at every start) when there is no writable place for the
    cache."""
    try:
        return nb.njit(f, nogil=True, fastmath=False, error_model="numpy", cache=True)
    except RuntimeError:
        return nb.njit(f, nogil=True, fastmath=False, error_model="numpy", cache=False)


@jit
def hermite(u, y0, y1, d0, d1):  # stress._hermite
    u2 = u * u
    return (y0 + u * d0 + u2 * (3 * (y1 - y0) - 2 * d0 - d1)
            + u2 * u * (2 * (y0 - y1) + d0 + d1))


@jit
def series(u):  # stress._series
    y = 4.0 * u * u
    acc = DC[NDC - 1]
    for j in range(NDC - 2, -1, -1):
        acc = acc * y + DC[j]
    return acc


@jit
def ratios(x, e):  # stress._ratios: sin u/u, sin(u−ε)/u, cos u, cos(u−ε), d(u)/u³
    s, c = math.sin(x), math.cos(x)
    sa, ca = math.sin(x - e), math.cos(x - e)
    if x < U_SERIES:
        dn = 4.0 * series(x)
    else:
        dn = (x - s * c) / (x * x * x)
    return s / x, sa / x, c, ca, dn


@jit
def pole_angle(t, tol):  # _scalar._pole_angle: Θ_a for ε ≥ 0.4 rad
    st, ct = math.sin(t), math.cos(t)
    k = min(int(t * INV_H), TN - 1)
    u = t * INV_H - k
    x = hermite(u, TY[k], TY[k + 1], TD[k], TD[k + 1])
    lo, hi = t, t + HALF_PI
    step = np.inf
    it = -1
    while it < 60 and step >= tol:
        s, c = math.sin(x), math.cos(x)
        s_d = s * ct - c * st
        c_d = c * ct + s * st
        d = PI - x + s * c
        gv = s_d * d - s * s * c_d
        dg = c_d * (d - 2 * s * c) - s * s * s_d
        if gv < 0:
            lo = x
        else:
            hi = x
        xn = x - gv / dg if dg != 0.0 else np.nan
        if not (lo - 1e-12 <= xn <= hi + 1e-12):
            xn = 0.5 * (lo + hi)
        step = abs(xn - x)
        x = xn
        it += 1
    if t == 0.0:
        return 0.0
    return min(max(x, t), t + HALF_PI)


@jit
def pole_complement(e, tol):  # _scalar._pole_complement: u = π − Θ_a for ε < 0.4
    k = min(int(e * INV_UH), UN - 1)
    w = e * INV_UH - k
    x = hermite(w, UY[k], UY[k + 1], UD[k], UD[k + 1])
    lo, hi = e, e + HALF_PI
    scale = x
    step = np.inf
    it = -1
    while it < 60 and step >= tol * scale:
        sigma, alpha, c, ca, dn = ratios(x, e)
        s2 = sigma * sigma
        gv = ca * dn - s2 * alpha
        dg = s2 * ca - alpha * (dn * x * x + 2.0 * sigma * c)
        if gv > 0:
            lo = x
        else:
            hi = x
        xn = x - x * (gv / dg) if dg != 0.0 else np.nan
        slack = 1e-12 * x
        if not (lo - slack <= xn <= hi + slack):
            xn = 0.5 * (lo + hi)
        step = abs(xn - x)
        scale = x
        x = xn
        it += 1
    return min(max(x, e), e + HALF_PI)


#: Hips per block of the force: the muscle loop runs over a block of hips at a time, in
#: straight loops that the compiler turns into SIMD (sqrt and division included: exact
#: IEEE operations, so the same bits as one hip at a time).
BLOCK = 256


@jit
def force_block(l, C, H, z, x, b0, nb, W, G):
    """Group sums g[component, group] (rows 3 · component + group of G) of the hips
    b0 ≤ i < b0 + nb, as _scalar.resultant_force_scalar sums them (W: work rows)."""
    S, Cs, HX, SZ, HH, CC = W[0], W[1], W[2], W[3], W[4], W[5]
    AX, AY, AZ, M3, M4, M5 = W[6], W[7], W[8], W[9], W[10], W[11]
    for j in range(nb):
        i = b0 + j
        s = 0.24 * l[i] / X0
        S[j] = s
        Cs[j] = math.sqrt(1.0 - s * s)
        HX[j] = x[i] / REF_X
        SZ[j] = z[i] / REF_Z
        HH[j] = H[i] / REF_H
        CC[j] = C[i] / REF_C
    for mm in range(9):
        m = ORDER[mm]
        f0, f1, f2 = F[m, 0], F[m, 1], F[m, 2]
        p0, p1, p2 = P[m, 0], P[m, 1], P[m, 2]
        a = PCSA[m]
        dy = f1 - p1
        if TROCH[m]:
            for j in range(nb):
                fx0, fz0 = f0 * HX[j], f2 * SZ[j]
                px, pz = p0 * HH[j], p2 * CC[j]
                s, c = S[j], Cs[j]
                dx = (fx0 * c - fz0 * s) - px
                dz = (fx0 * s + fz0 * c) - pz
                k = a / math.sqrt(dx * dx + dy * dy + dz * dz)
                ax, ay, az = dx * k, dy * k, dz * k
                AX[j], AY[j], AZ[j] = ax, ay, az
                M3[j] = p1 * az - pz * ay
                M4[j] = pz * ax - px * az
                M5[j] = px * ay - p1 * ax
        else:
            for j in range(nb):
                px, pz = p0 * HH[j], p2 * CC[j]
                s, c = S[j], Cs[j]
                dx = (f0 * c - f2 * s) - px
                dz = (f0 * s + f2 * c) - pz
                k = a / math.sqrt(dx * dx + dy * dy + dz * dz)
                ax, ay, az = dx * k, dy * k, dz * k
                AX[j], AY[j], AZ[j] = ax, ay, az
                M3[j] = p1 * az - pz * ay
                M4[j] = pz * ax - px * az
                M5[j] = px * ay - p1 * ax
        q = GROUP[m]
        if FIRST[m]:
            for row, T in enumerate((AX, AY, AZ, M3, M4, M5)):
                Gr = G[3 * row + q]
                for j in range(nb):
                    Gr[j] = T[j]
        else:
            for row, T in enumerate((AX, AY, AZ, M3, M4, M5)):
                Gr = G[3 * row + q]
                for j in range(nb):
                    Gr[j] += T[j]


@jit
def hips(l, C, H, z, x, r, ce, bounds, i0, i1, tol,
         R, mag, thR, ten, mf, fval,
         pole, pth, pphi, tha, p0o, pmo, gpo, fao, pwba, sval, code, bval):
    """Hips i0 ≤ i < i1; returns the index of a hip with an input outside its range
    (the outputs are then incomplete), or −1."""
    nan = np.nan
    G = np.empty((18, BLOCK))
    W = np.empty((12, BLOCK))
    for b0 in range(i0, i1, BLOCK):
        nb = min(BLOCK, i1 - b0)
        for i in range(b0, b0 + nb):
            for j, v in enumerate((l[i], C[i], H[i], z[i], x[i], r[i], ce[i])):
                if bounds[j, 3] < v and v < bounds[j, 4]:
                    continue  # well inside: no division
                w = v / bounds[j, 0]
                if not (bounds[j, 1] <= w and w <= bounds[j, 2]):
                    return i
        force_block(l, C, H, z, x, b0, nb, W, G)
        for jj in range(nb):
            i = b0 + jj
            li, ri, cei = l[i], r[i], ce[i]
            # Reduction model (§2): the moment balance, _scalar.resultant_force_scalar.
            g30, g31, g32 = G[9, jj], G[10, jj], G[11, jj]
            g40, g41, g42 = G[12, jj], G[13, jj], G[14, jj]
            g50, g51, g52 = G[15, jj], G[16, jj], G[17, jj]
            rhs_y = -(0.5 * li - WL * 0.24 * li)
            c10 = g32 * g51 - g31 * g52  # force._cofactors
            c11 = g30 * g52 - g32 * g50
            c12 = g31 * g50 - g30 * g51
            det = g40 * c10 + g41 * c11 + g42 * c12
            okf = abs(det) > 1e-18
            inv = rhs_y / (det if okf else 1.0)
            s0, s1, s2 = c10 * inv, c11 * inv, c12 * inv
            okf = okf and s0 >= 0.0 and s1 >= 0.0 and s2 >= 0.0
            fval[i] = okf
            if okf:
                R0 = G[0, jj] * s0 + G[1, jj] * s1 + G[2, jj] * s2 + (1.0 - WL)
                R1 = G[3, jj] * s0 + G[4, jj] * s1 + G[5, jj] * s2
                R2 = G[6, jj] * s0 + G[7, jj] * s1 + G[8, jj] * s2
                Rm = math.sqrt(R0 * R0 + R1 * R1 + R2 * R2)
                trr = math.atan2(-R2, R0)
                R[i, 0], R[i, 1], R[i, 2] = R0, R1, R2
                ten[i, 0], ten[i, 1], ten[i, 2] = s0, s1, s2
                for m in range(9):
                    mf[i, m] = (s0, s1, s2)[GROUP[m]] * PCSA[m]
                mag[i], thR[i] = Rm, trr
            else:  # NaN out; the stress gets |R| = 1, ϑR = 0.1 as in analyse_batch
                R[i, 0] = R[i, 1] = R[i, 2] = nan
                ten[i, 0] = ten[i, 1] = ten[i, 2] = nan
                for m in range(9):
                    mf[i, m] = nan
                mag[i] = thR[i] = nan
                Rm, trr = 1.0, 0.1
            # Contact stress (§3.1-3.2), _scalar.contact_stress_frontal_scalar.
            signed = HALF_PI - cei - trr
            tra = abs(signed)
            if signed >= 0:
                eps = cei + trr
            else:  # stress._frontal_complement
                a = PI - cei
                b = a - PI
                err = (PI - (a - b)) + (-cei - b)
                eps = ((a - trr) + err) + PI_LO
            into = Rm > 0 and eps > 0
            ok = False
            ta = tf = p0 = pm = gp = 0.0
            if into:
                if eps >= EPS_SWITCH:
                    ta = pole_angle(tra, tol)
                    tf = PI - ta
                    if tf >= MIN_FA:
                        ok = True
                        d = PI - ta + math.sin(ta) * math.cos(ta)
                        p0 = 3.0 * Rm * math.cos(ta - tra) / (2.0 * (ri * ri) * d)
                        pm = p0 if ta <= HALF_PI else p0 * math.cos(ta - HALF_PI)
                        gp = -(p0 / ri) * math.cos(ta)
                else:
                    tf = pole_complement(eps, tol)
                    ta = PI - tf
                    if tf >= MIN_FA:
                        ok = True
                        sigma, alpha, cu, _, dn = ratios(tf, eps)
                        p0 = 3.0 * Rm * alpha / (2.0 * (ri * ri) * (tf * tf) * dn)
                        if ta <= HALF_PI:
                            pm = p0
                        else:
                            pm = 3.0 * Rm * alpha * sigma / (2.0 * (ri * ri) * tf * dn)
                        gp = (p0 / ri) * cu
            ok = ok and okf  # no stress without a force (the stand-in |R| = 1)
            sval[i] = ok
            bval[i] = ok
            if ok:
                theta = (ta if signed >= 0 else -ta) - HALF_PI + cei
                pole[i, 0] = -math.cos(theta)
                pole[i, 1] = 0.0
                pole[i, 2] = -math.sin(theta)
                pth[i] = theta
                pphi[i] = PI if theta > 0 else 0.0
                tha[i], p0o[i], pmo[i], gpo[i], fao[i] = ta, p0, pm, gp, tf
                pwba[i] = ta <= HALF_PI
                code[i] = 0
            else:
                pole[i, 0] = pole[i, 1] = pole[i, 2] = nan
                pth[i] = tha[i] = p0o[i] = pmo[i] = gpo[i] = fao[i] = nan
                pphi[i] = 0.0
                pwba[i] = False
                code[i] = 3 if not okf else (2 if into else 1)
    return -1
