"""Single-pass kernel of :func:`hipmodel.analysis.analyse_batch`: the reduction model
(docs/models.md §2) and the frontal-plane contact stress (§3.1-3.2) for a block of hips,
written in place into preallocated outputs.

The vectorised public functions (:func:`hipmodel.force.resultant_force`,
:func:`hipmodel.stress.contact_stress_frontal`) stack (6, 9, N) temporaries and allocate
a new array per operation. This kernel repeats *the same floating-point operations in
the same order* (so float64 results are bit-identical to them and to the one-hip path of
:mod:`hipmodel._scalar`), but loops over the nine muscles with in-place ufuncs on
block-sized scratch buffers that stay in cache, and writes every result straight into
its slice of the output. Hips near the acetabular rim (ε < 0.4 rad, the u = π − Θ_a
form) and the hips that need more than one Newton step are rare; they go through the
very functions of :mod:`hipmodel.stress` on their subset.

In float32 (population studies) the same code runs on float32 buffers; the Newton
iteration stops at a step below :data:`TOL_FLOAT32` and the near-rim subset is solved in
float64. Measured on 1e5 hips over the whole input ranges
(``tests/hipmodel/test_kernel.py``): |R|, p0, p_max and ϑ_F within 4e-6 relative of
float64, the angles ϑR, Θ_a, Θ within 2e-7 rad, G_p within 1e-5 · p0/r and the group
tensions within 1e-5 of the largest one (bounds :data:`FLOAT32_RTOL`,
:data:`FLOAT32_ATOL_ANGLE`); a hip whose group tension or functional angle lies within
float32 round-off of its limit may be classified differently (none of those 1e5).
"""

from __future__ import annotations

import numpy as np

import hipmodel.stress as _st
from hipmodel.force import _GROUP_INDEX, _GROUP_OF, _NINE, _TROCHANTERIC, LEG_WEIGHT_FRACTION
from hipmodel.muscles import FEMUR_LENGTH_M, REFERENCE_PELVIS_M

__all__ = ["FORCE_FIELDS", "STRESS_FIELDS", "BATCH_REASONS", "allocate", "solve_block",
           "FLOAT32_RTOL", "FLOAT32_ATOL_ANGLE", "TOL_FLOAT32"]

#: Newton step below which the float32 pole iteration stops [rad] (~40 ulp at π/2;
#: the float64 tolerance of 1e-10 rad is below float32 resolution).
TOL_FLOAT32 = 1e-5
#: Bound on the float32 error, relative to the float64 value: |R|, p0, p_max, ϑ_F; to
#: p0/r for G_p; to the largest tension for the tensions [1].
FLOAT32_RTOL = 1e-5
#: Bound on the float32 error of the angles ϑR, Θ_a, Θ [rad].
FLOAT32_ATOL_ANGLE = 1e-6

_PI = float(np.pi)
_HALF_PI = _PI / 2
_TOL64 = 1e-10
_MAX_ITER = 60
_SLACK = 1e-12

FORCE_FIELDS = {"R": 3, "magnitude": 0, "theta_R": 0, "tensions": 3, "muscle_forces": 9,
                "valid": 0}
STRESS_FIELDS = {"pole": 3, "pole_theta": 0, "pole_phi": 0, "theta_a": 0, "p0": 0,
                 "p_max": 0, "gradient_index": 0, "functional_angle": 0,
                 "pole_in_weight_bearing_area": 0, "valid": 0, "reason_code": 0}
#: Texts of the uint8 ``reason_code`` of a batch (its index): 0 valid, 1 the force
#: points at or beyond the rim, 2 the weight-bearing area is too small, 3 no force (the
#: reduction model refuses the hip: a negative muscle-group tension).
BATCH_REASONS = ("", _st.OUTSIDE, _st.TOO_SMALL, "negative_group_tension")

_REF = REFERENCE_PELVIS_M
_X0 = float(FEMUR_LENGTH_M)
# Muscles in the order of the sums of force._solve_flat: per group idx[1:], then idx[0].
_ORDER = [i for idx in _GROUP_INDEX for i in idx[1:] + idx[:1]]
_FIRST = {idx[1] if len(idx) > 1 else idx[0] for idx in _GROUP_INDEX}
_MUSCLES = []
for _i in range(9):
    _p, _f = (tuple(float(v) for v in a[_i]) for a in (_NINE.pelvic, _NINE.femoral))
    _MUSCLES.append((_p, _f, bool(_TROCHANTERIC[_i]), float(_NINE.pcsa[_i]),
                     int(_GROUP_OF[_i])))
# Distinct femoral points (medius and minimus share theirs across the three groups):
# each is scaled and rotated once per block.
_FEMORAL_KEYS = sorted({(m[1][0], m[1][2], m[2]) for m in _MUSCLES})
_RHS_K = LEG_WEIGHT_FRACTION * 0.24  # as in force._solve_flat: (W_L · 0.24) · l
_W = 1.0 - LEG_WEIGHT_FRACTION
_TABLES = {np.dtype(np.float64): (_st._TABLE_Y, _st._TABLE_D),
           np.dtype(np.float32): (_st._TABLE_Y.astype(np.float32),
                                  _st._TABLE_D.astype(np.float32))}
_INV_TH = float(1.0 / _st._TABLE_H)


def allocate(n: int, dtype: np.dtype) -> tuple[dict, dict]:
    """Uninitialised outputs of ``n`` hips: the fields of ForceResult and BatchStress
    (``reason_code`` zero-filled, i.e. valid)."""
    def one(name, width):
        if name == "reason_code":
            return np.zeros(n, dtype=np.uint8)
        kind = bool if name in ("valid", "pole_in_weight_bearing_area") else dtype
        return np.empty((n, width) if width else n, dtype=kind)
    return ({k: one(k, w) for k, w in FORCE_FIELDS.items()},
            {k: one(k, w) for k, w in STRESS_FIELDS.items()})


class Scratch:
    """Block-sized work buffers of one thread (reused for every block)."""

    def __init__(self, size: int, dtype: np.dtype) -> None:
        self.size, self.dtype = size, np.dtype(dtype)
        self._pool: dict[str, np.ndarray] = {}

    def __call__(self, name: str, n: int, kind=None) -> np.ndarray:
        a = self._pool.get(name)
        if a is None:
            a = self._pool[name] = np.empty(self.size, dtype=kind or self.dtype)
        return a[:n]


def _copy(dst, src):
    np.copyto(dst, src)
    return dst


def _force(l, C, H, z, x, S, n, fo, sl):
    """Reduction model of §2 (force._solve_flat, same operations) into fo[...][sl];
    returns the in-block buffers of |R|, ϑR and the force validity."""
    mul, sub, add = np.multiply, np.subtract, np.add
    s = mul(l, 0.24, out=S("s", n))
    np.divide(s, _X0, out=s)  # b / x0 = sin ϑ
    c = mul(s, s, out=S("c", n))
    sub(1.0, c, out=c)
    np.sqrt(c, out=c)
    hx = np.divide(x, float(_REF["x"]), out=S("hx", n))
    sz = np.divide(z, float(_REF["z"]), out=S("sz", n))
    hh = np.divide(H, float(_REF["H"]), out=S("hh", n))
    cc = np.divide(C, float(_REF["C"]), out=S("cc", n))
    t1, t2 = S("t1", n), S("t2", n)
    rot = {}
    for key in _FEMORAL_KEYS:  # rotate the femoral point by −ϑ (§2 step 2)
        f0, f2, troch = key
        fxr, fzr = S(f"fx{key}", n), S(f"fz{key}", n)
        if troch:
            a0 = mul(hx, f0, out=S("a0", n))
            a2 = mul(sz, f2, out=S("a2", n))
            mul(a0, c, out=fxr)
            mul(a2, s, out=t1)
            sub(fxr, t1, out=fxr)
            mul(a0, s, out=fzr)
            mul(a2, c, out=t1)
            add(fzr, t1, out=fzr)
        else:
            mul(c, f0, out=fxr)
            mul(s, f2, out=t1)
            sub(fxr, t1, out=fxr)
            mul(s, f0, out=fzr)
            mul(c, f2, out=t1)
            add(fzr, t1, out=fzr)
        rot[key] = (fxr, fzr)
    g = [[S(f"g{j}{k}", n) for k in range(3)] for j in range(6)]  # g[component][group]
    px, pz, dx, dz, q = (S(k, n) for k in ("px", "pz", "dx", "dz", "q"))
    ax, ay, az = S("ax", n), S("ay", n), S("az", n)
    for i in _ORDER:
        (p0, p1, p2), (f0, f1, f2), troch, pcsa, grp = _MUSCLES[i]
        fxr, fzr = rot[(f0, f2, troch)]
        mul(hh, p0, out=px)
        mul(cc, p2, out=pz)
        sub(fxr, px, out=dx)
        dy = f1 - p1
        sub(fzr, pz, out=dz)
        mul(dx, dx, out=q)
        add(q, dy * dy, out=q)
        mul(dz, dz, out=t1)
        add(q, t1, out=q)
        np.sqrt(q, out=q)
        np.divide(pcsa, q, out=q)  # k = A_i / |r'_i − r_i|
        mul(dx, q, out=ax)
        mul(q, dy, out=ay)
        mul(dz, q, out=az)
        first = i in _FIRST
        for comp, (u, ua, v, va) in enumerate((
                (ax, None, None, None), (ay, None, None, None), (az, None, None, None),
                (az, p1, pz, ay), (pz, ax, px, az), (px, ay, ax, p1))):
            if comp < 3:
                term = u
            else:  # r_i × A_i e_i, the products in the order of force._solve_flat
                if comp == 3:
                    mul(u, ua, out=t1)  # py · az
                    mul(v, va, out=t2)  # pz · ay
                elif comp == 4:
                    mul(u, ua, out=t1)  # pz · ax
                    mul(v, va, out=t2)  # px · az
                else:
                    mul(u, ua, out=t1)  # px · ay
                    mul(v, va, out=t2)  # py · ax
                sub(t1, t2, out=t1)
                term = t1
            acc = g[comp][grp]
            if first:
                np.copyto(acc, term)
            else:
                add(acc, term, out=acc)
    # Cramer's rule on the moment rows (force._cofactors), σ_g = rhs_y cof(1, g) / det.
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = g[3], g[4], g[5]
    c10, c11, c12, det = S("c10", n), S("c11", n), S("c12", n), S("det", n)
    for out, (u, v, w_, y) in ((c10, (a02, a21, a01, a22)), (c11, (a00, a22, a02, a20)),
                               (c12, (a01, a20, a00, a21))):
        mul(u, v, out=out)
        mul(w_, y, out=t1)
        sub(out, t1, out=out)
    mul(a10, c10, out=det)
    mul(a11, c11, out=t1)
    add(det, t1, out=det)
    mul(a12, c12, out=t1)
    add(det, t1, out=det)
    ok = np.greater(np.abs(det, out=t1), 1e-18, out=S("ok", n, bool))
    np.copyto(det, 1.0, where=~ok)
    rhs = mul(l, 0.5, out=S("rhs", n))
    mul(l, _RHS_K, out=t1)
    sub(rhs, t1, out=rhs)
    np.negative(rhs, out=rhs)
    np.divide(rhs, det, out=rhs)  # inv
    sig = [mul(cf, rhs, out=cf) for cf in (c10, c11, c12)]
    valid = fo["valid"][sl]
    np.copyto(valid, ok)
    for sg in sig:
        valid &= np.greater_equal(sg, 0.0, out=S("b1", n, bool))
    bad = ~valid
    anybad = bool(bad.any())
    R = [S("R0", n), S("R1", n), S("R2", n)]
    for j in range(3):
        mul(g[j][0], sig[0], out=R[j])
        mul(g[j][1], sig[1], out=t1)
        add(R[j], t1, out=R[j])
        mul(g[j][2], sig[2], out=t1)
        add(R[j], t1, out=R[j])
    add(R[0], _W, out=R[0])
    if anybad:
        for a in (*R, *sig):
            np.copyto(a, np.nan, where=bad)
    for j in range(3):
        fo["R"][sl, j] = R[j]
        fo["tensions"][sl, j] = sig[j]
    mf = fo["muscle_forces"]
    for i, m in enumerate(_MUSCLES):
        mul(sig[m[4]], m[3], out=mf[sl, i])
    mag = fo["magnitude"][sl]
    mul(R[0], R[0], out=mag)
    mul(R[1], R[1], out=t1)
    add(mag, t1, out=mag)
    mul(R[2], R[2], out=t1)
    add(mag, t1, out=mag)
    np.sqrt(mag, out=mag)
    th = fo["theta_R"][sl]
    np.arctan2(np.negative(R[2], out=t1), R[0], out=th)
    # The stress gets |R| = 1, ϑR = 0.1 for a force-invalid hip, as analyse_batch did.
    Rm, trr = _copy(S("Rm", n), mag), _copy(S("trr", n), th)
    if anybad:
        np.copyto(Rm, 1.0, where=bad)
        np.copyto(trr, 0.1, where=bad)
    return Rm, trr


def _hermite_table(t, S, n, dtype):
    """stress._table(t) with in-place operations (the same arithmetic)."""
    Y, D = _TABLES[dtype]
    mul, sub, add = np.multiply, np.subtract, np.add
    w = mul(t, _INV_TH, out=S("hw", n))
    k = S("hk", n, np.intp)
    k[:] = w  # truncation, as astype(np.intp)
    np.minimum(k, _st._TABLE_N - 1, out=k)
    u = sub(w, k, out=w)
    y0, y1 = np.take(Y, k, out=S("y0", n)), S("y1", n)
    d0, d1 = np.take(D, k, out=S("d0", n)), S("d1", n)
    k += 1
    np.take(Y, k, out=y1)
    np.take(D, k, out=d1)
    u2 = mul(u, u, out=S("u2", n))
    x = S("x0", n)
    t1, t2 = S("h1", n), S("h2", n)
    mul(u, d0, out=x)
    add(y0, x, out=x)  # y0 + u d0
    sub(y1, y0, out=t1)
    mul(t1, 3.0, out=t1)
    mul(d0, 2.0, out=t2)
    sub(t1, t2, out=t1)
    sub(t1, d1, out=t1)
    mul(u2, t1, out=t1)
    add(x, t1, out=x)  # + u² (3 (y1 − y0) − 2 d0 − d1)
    mul(u2, u, out=u2)
    sub(y0, y1, out=t1)
    mul(t1, 2.0, out=t1)
    add(t1, d0, out=t1)
    add(t1, d1, out=t1)
    mul(u2, t1, out=t1)
    add(x, t1, out=x)  # + u³ (2 (y0 − y1) + d0 + d1)
    return x


def _first_newton(x0, t, st, ct, S, n):
    """stress._newton(x0, t, st, ct, t, t + π/2) in place: (x1, lo, hi)."""
    mul, sub, add = np.multiply, np.subtract, np.add
    s, c = np.sin(x0, out=S("ns", n)), np.cos(x0, out=S("nc", n))
    sd, cd, d, g, dg = (S(k, n) for k in ("nsd", "ncd", "nd", "ng", "ndg"))
    t1 = S("nt1", n)
    mul(s, ct, out=sd)
    mul(c, st, out=t1)
    sub(sd, t1, out=sd)  # sin(Θ − ϑ_Ra)
    mul(c, ct, out=cd)
    mul(s, st, out=t1)
    add(cd, t1, out=cd)  # cos(Θ − ϑ_Ra)
    sub(_PI, x0, out=d)
    mul(s, c, out=t1)
    add(d, t1, out=d)
    ss = mul(s, s, out=S("nss", n))
    mul(sd, d, out=g)
    mul(ss, cd, out=t1)
    sub(g, t1, out=g)  # g = sin(Θ − ϑ_Ra) d − sin²Θ cos(Θ − ϑ_Ra)
    mul(s, 2.0, out=s)
    mul(s, c, out=s)  # (2 s) c
    sub(d, s, out=dg)
    mul(cd, dg, out=dg)
    mul(ss, sd, out=t1)
    sub(dg, t1, out=dg)
    neg = np.less(g, 0.0, out=S("nneg", n, bool))
    lo = _copy(S("lo", n), t)
    np.copyto(lo, x0, where=neg)
    hi = add(t, _HALF_PI, out=S("hi", n))
    np.copyto(hi, x0, where=~neg)
    xn = S("x1", n)
    with np.errstate(divide="ignore", invalid="ignore"):
        np.divide(g, dg, out=xn)
    sub(x0, xn, out=xn)
    inb = np.greater_equal(xn, sub(lo, _SLACK, out=t1), out=S("inb", n, bool))
    inb &= np.less_equal(xn, add(hi, _SLACK, out=t1), out=S("b2", n, bool))
    if not inb.all():
        add(lo, hi, out=t1)
        mul(t1, 0.5, out=t1)
        np.copyto(xn, t1, where=~inb)
    return xn, lo, hi


def _stress(Rm, trr, ce, r, S, n, so, sl, dtype, tol):
    """Frontal-plane cosine model (stress.contact_stress_frontal with strict=False and
    stress.acetabular_stress, same operations) into so[...][sl]; returns its validity."""
    mul, sub, add = np.multiply, np.subtract, np.add
    t1, t2 = S("t1", n), S("t2", n)
    signed = sub(_HALF_PI, ce, out=S("signed", n))
    sub(signed, trr, out=signed)
    tra = np.abs(signed, out=S("tra", n))
    eps = add(ce, trr, out=S("eps", n))  # lateral side: ε = ϑCE + ϑR
    med = np.flatnonzero(signed < 0)
    if med.size:  # medial side, π carried in two parts (stress._frontal_complement)
        eps[med] = _st._frontal_complement(ce[med], trr[med], signed[med])
    into = np.greater(Rm, 0.0, out=S("into", n, bool))
    into &= np.greater(eps, 0.0, out=S("b1", n, bool))
    near = np.less(eps, _st._EPS_SWITCH, out=S("near", n, bool))
    near &= into
    far = np.logical_and(into, ~near, out=S("far", n, bool))
    allfar = bool(far.all())
    t = tra if allfar else _copy(S("tfar", n), tra)
    if not allfar:  # stand-ins where the Θ_a form is not used, as in stress._pole
        np.copyto(t, 0.25, where=~far)
    st, ct = np.sin(t, out=S("st", n)), np.cos(t, out=S("ct", n))
    x0 = _hermite_table(t, S, n, dtype)
    x, lo, hi = _first_newton(x0, t, st, ct, S, n)
    todo = np.flatnonzero(np.greater_equal(np.abs(sub(x, x0, out=t1), out=t1), tol * 1.0,
                                           out=S("b2", n, bool)) & far)
    for _ in range(_MAX_ITER):  # stress._iterate: the rare hips not yet converged
        if todo.size == 0:
            break
        xi, lo_i, hi_i = _st._newton(x[todo], t[todo], st[todo], ct[todo], lo[todo],
                                     hi[todo])
        more = np.abs(xi - x[todo]) >= tol * 1.0
        x[todo], lo[todo], hi[todo] = xi, lo_i, hi_i
        todo = todo[more]
    np.clip(x, t, add(t, _HALF_PI, out=t1), out=x)
    np.copyto(x, 0.0, where=np.equal(t, 0.0, out=S("b2", n, bool)))
    ta = x
    # Θ_a form (Daniel 2004, Eq. 4.46).
    s, c = np.sin(ta, out=S("s", n)), np.cos(ta, out=S("c", n))
    d = sub(_PI, ta, out=S("d", n))
    add(d, mul(s, c, out=t1), out=d)
    p0 = so["p0"][sl]
    np.cos(sub(ta, tra, out=t1), out=t1)
    mul(Rm, 3.0, out=p0)
    mul(p0, t1, out=p0)
    mul(r, r, out=t2)
    mul(t2, 2.0, out=t2)
    mul(t2, d, out=t2)
    np.divide(p0, t2, out=p0)
    pmax = so["p_max"][sl]
    np.copyto(pmax, p0)
    bi = np.flatnonzero(np.greater(ta, _HALF_PI, out=S("beyond", n, bool)))
    if bi.size:  # pole beyond the rim: peak at the rim; cos only where it is needed
        pmax[bi] = p0[bi] * np.cos(ta[bi] - _HALF_PI)
    tf = so["functional_angle"][sl]
    sub(_PI, ta, out=tf)
    gp = so["gradient_index"][sl]
    np.divide(p0, r, out=gp)
    np.negative(gp, out=gp)
    mul(gp, c, out=gp)
    ni = np.flatnonzero(near)
    if ni.size:  # u = π − Θ_a form near the rim (stress._solve, acetabular_stress)
        f8 = np.float64
        e = eps[ni].astype(f8)
        tol_u = _TOL64 if dtype == np.float64 else float(tol)
        xu = _st._iterate(_st._newton_u, _st._utable(e), (e,), e, e + np.pi / 2, tol_u,
                          _MAX_ITER, lambda v: v)
        xu = np.clip(xu, e, e + np.pi / 2)
        Ri, ri = Rm[ni].astype(f8), r[ni].astype(f8)
        tai = np.pi - xu
        sigma, alpha, cx, _, dn = _st._ratios(xu, e)
        with np.errstate(over="ignore", divide="ignore"):
            p0i = 3.0 * Ri * alpha / (2.0 * ri ** 2 * (xu * xu) * dn)
            rim = 3.0 * Ri * alpha * sigma / (2.0 * ri ** 2 * xu * dn)
            pmax[ni] = np.where(tai <= np.pi / 2, p0i, rim)
            gp[ni] = (p0i / ri) * cx
        p0[ni] = p0i
        tf[ni] = xu
        ta[ni] = tai
    # Validity (stress._validity) and the outputs of contact_stress_frontal.
    valid = so["valid"][sl]
    np.greater_equal(tf, _st.MIN_FUNCTIONAL_ANGLE, out=valid)
    valid &= into
    if not valid.all():
        bad = ~valid
        code = so["reason_code"][sl]
        code[bad & into] = 2  # BATCH_REASONS[2], TOO_SMALL
        code[~into] = 1  # BATCH_REASONS[1], OUTSIDE
        for a in (ta, p0, pmax, gp, tf):
            np.copyto(a, np.nan, where=bad)
    so["theta_a"][sl] = ta
    side = np.greater_equal(signed, 0.0, out=S("b2", n, bool))
    theta = so["pole_theta"][sl]
    np.copyto(theta, ta)
    np.negative(theta, out=theta, where=~side)  # side · Θ_a with side = ±1: exact
    sub(theta, _HALF_PI, out=theta)
    add(theta, ce, out=theta)
    pole = so["pole"]
    np.negative(np.cos(theta, out=t1), out=pole[sl, 0])
    pole[sl, 1] = 0.0
    if not valid.all():
        pole[sl, 1][~valid] = np.nan
    np.negative(np.sin(theta, out=t1), out=pole[sl, 2])
    phi = so["pole_phi"][sl]
    phi[:] = 0.0
    np.copyto(phi, _PI, where=np.greater(theta, 0.0, out=S("b1", n, bool)))
    np.less_equal(ta, _HALF_PI, out=so["pole_in_weight_bearing_area"][sl])
    return valid


def solve_block(inputs, fo, so, sl, S, dtype):
    """Force and intact stress of the hips ``sl`` of the flat float64 ``inputs``
    (l, C, H, z, x, r, ϑCE [m, rad]) into the outputs ``fo``, ``so`` (see
    :func:`allocate`), with the work buffers ``S`` (:class:`Scratch`)."""
    n = sl.stop - sl.start
    if dtype == np.float64:
        l, C, H, z, x, r, ce = (a[sl] for a in inputs)
        tol = _TOL64
    else:
        l, C, H, z, x, r, ce = (_copy(S(f"in{k}", n), a[sl]) for k, a in enumerate(inputs))
        tol = TOL_FLOAT32
    with np.errstate(invalid="ignore", divide="ignore"):
        Rm, trr = _force(l, C, H, z, x, S, n, fo, sl)
        _stress(Rm, trr, ce, r, S, n, so, sl, np.dtype(dtype), tol)
    nof = ~fo["valid"][sl]
    if nof.any():  # the stress of the stand-in force |R| = 1 is no result
        so["valid"][sl][nof] = False
        so["reason_code"][sl][nof] = 3  # BATCH_REASONS[3]
        so["pole_in_weight_bearing_area"][sl][nof] = False
        for k in ("pole", "pole_theta", "theta_a", "p0", "p_max", "gradient_index",
                  "functional_angle"):
            so[k][sl][nof] = np.nan
        so["pole_phi"][sl][nof] = 0.0
